# State of the forward plant simulator at one integration step.
# SI units throughout; SoC is a fraction 0..1; signs: positive torque drives the car,
# positive battery current and power discharge the battery.

# Stamp of the step (sim time in lockstep mode, wall time in realtime mode).
std_msgs/Header header
# Index k of the 100 Hz step this state belongs to; a command answers it with the same k.
uint64 step

# Longitudinal motion
float64 position_m               # distance travelled (the odometer)
float64 latitude_deg             # GPS fix of the car (the replayed trip's track at position_m)
float64 longitude_deg
float64 speed_mps                # vehicle speed
float64 speed_reference_mps      # speed of the replayed trip at this time
float64 acceleration_mps2        # vehicle acceleration
float64 grade_rad                # road slope angle theta (positive uphill)
float64 wheel_torque_demand_nm   # driver's wheel torque demand T_d

# Battery
float64 soc                      # state of charge x, 0..1
float64 battery_current_a        # cell current I (= pack current, cells in series)
float64 battery_voltage_v        # pack terminal voltage
float64 battery_power_w          # net battery power P_bat (Eq. 9)

# Powertrain
bool engine_on
uint8 gear                       # 1..5; 0 = neutral
float64 engine_speed_radps
float64 engine_torque_nm
float64 motor_speed_radps
float64 motor_torque_nm
float64 brake_torque_nm          # friction brake torque at the wheels (>= 0)

# Accumulated figures since trip start
float64 fuel_rate_kgps
float64 fuel_used_kg
float64 ah_throughput_ah         # integral of |I| dt
uint32 engine_starts

# Faults: bit set of what the plant had to correct in this step, and a running count.
uint32 FAULT_NONE = 0
uint32 FAULT_COMMAND_NOT_FINITE = 1     # NaN or infinite torque reference
uint32 FAULT_COMMAND_CLIPPED = 2        # torque reference outside a physical limit
uint32 FAULT_COMMAND_STALE = 4          # command answered an older step
uint32 FAULT_COMMAND_TIMEOUT = 8        # no command within the timeout
uint32 FAULT_BATTERY_LIMIT = 16         # battery current or SoC limit enforced
uint32 FAULT_SPEED_SHORTFALL = 32       # powertrain could not deliver the demand
uint32 fault_flags
uint32 fault_count

# True on the last state of a replayed trip.
bool trip_finished
