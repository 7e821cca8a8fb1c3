# Closed-loop calibration of the plans on the training trips (phev_bringup.calibration):
# the calibrated laws' proportional gain at the route's start (EUR per unit SoC per unit SoC
# error; it grows as L / max(L - z, landing_min_m) towards the end), and the price scales
# each plan is tried with on its scenario's training trips (the best by fuel at x_f plus
# the landing penalty is kept). kp and landing_min_m: tools/tune_landing.py on the shipped
# routes' training trips (docs/architecture.md, "Calibrated plans", has the grid and scores).
calibration:
  kp: 5.0
  landing_min_m: 1000.0
  price_scales: [0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.25, 1.3]
