# A precomputed discharge strategy for one route (paper Sec. 3), as shipped to the car.
# The route model has N segments between N+1 boundaries along the distance z.
# Arrays a method does not produce are empty.

std_msgs/Header header
string route_id

uint8 METHOD_CONVEX_DETAILED = 0    # SoC reference, detailed convex model (Eqs. 14-15, SOCP)
uint8 METHOD_CONVEX_SIMPLIFIED = 1  # SoC reference, simplified convex model (Eq. 16, QCLP)
uint8 METHOD_DYNAMIC_PROGRAMMING = 2  # cost-to-go J(z, x) by dynamic programming (Eq. 17)
uint8 METHOD_DP_EXPECTED = 3  # the same, J the expected cost over the training trips' demands (Sec. 6)
uint8 method

# Route model (Sec. 4)
float64[] segment_boundaries_m    # N+1 positions z_k
float64[] boundary_altitude_m     # N+1 fitted altitudes
float64[] boundary_speed_mps      # N+1 fitted speeds (the PWL speed profile)
float64[] segment_speed_mps       # N speeds v_k
float64[] segment_grade_rad       # N road slopes theta_k
float64[] segment_time_s          # N travel times t_k

# SoC limits the plan was computed for
float64 initial_soc
float64 final_soc

# Approach A: SoC reference at each boundary (N+1) and the initial equivalence factor
float64[] soc_reference
float64 lambda0                   # EUR per unit SoC

# Approach B: SoC grid (M points) and cost-to-go J, row-major (N+1) x M, in EUR
float32[] soc_grid
float32[] cost_to_go

# Prediction and provenance
float64 predicted_fuel_kg
float64 predicted_cost_eur
string solver
string status
float64 solve_time_s

# Closed-loop calibration on the training trips (phev_planner.calibration), used by the
# *_calibrated laws; calibration_trips = 0: none (the plan is the paper's method only)
uint32 calibration_trips
float64 calibration_price_scale       # multiplies the plan's price of charge (lambda0, or dJ/dx)
float64 calibration_kp                # EUR per unit SoC per unit SoC error, at the route's start
float64 calibration_landing_min_m     # d_min of the landing gain L / max(L - z, d_min)
float64 calibration_fuel_before_kg    # training trips' mean fuel at x_f with the paper's law
float64 calibration_fuel_after_kg     # ... with the calibrated law
float64 calibration_final_soc_before  # training trips' mean final SoC with the paper's law
float64 calibration_final_soc_after   # ... with the calibrated law

# Route geometry: the GPS position of each boundary, so that the ECMS can locate the car on the
# route by its GPS fix (without it, by its odometer). A count and one array of (latitude,
# longitude) pairs, not two arrays: rclpy's serialize_message pads an empty float64 array to
# 8 bytes in its size estimate, so two empty arrays would leave bytes that rosbags refuses;
# after the count this one starts 8-aligned whatever the fields before it hold.
uint32 geometry_points               # N+1, or 0: no geometry
float64[] boundary_lat_lon_deg       # latitude, longitude of boundary 0, then of boundary 1, ...

# The SoC reference the calibrated laws pull to, N+1 values (empty: soc_reference): the
# plan's own blended with the training trips' hindsight trajectory (phev_comparison.calibration).
# float32 and last: an empty float64 array here would meet rclpy's size estimate (above).
float32[] calibration_soc_reference
