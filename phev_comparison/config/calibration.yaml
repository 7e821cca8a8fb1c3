# Closed-loop calibration of the plans on the training trips (phev_comparison.calibration):
# the calibrated laws' proportional gain at the route's start (EUR per unit SoC per unit SoC
# error; it grows as L / max(L - z, landing_min_m) towards the end), and the price scales
# each plan is tried with on its scenario's training trips: the coarse grid, then the best
# +- each refine step in turn (9 candidates; the best by fuel at x_f plus the landing
# penalty is kept). A plan whose lambda0 is far off (a detailed plan of a synthetic
# commuter had -7.8 EUR per unit SoC where the oracle's lambda* is about -5.3) needs the
# wide coarse grid. kp and landing_min_m: `tools/tune_landing.py --held-out` on the shipped
# routes' training trips, each left out of the fit in turn and driven with the plan of the
# others (docs/architecture.md, "Calibrated plans", has the grid and scores). kp_factors: while
# the best pair so far leaves a training trip outside x_f +- 0.005, the search is run again
# around its scale with kp times the next factor (a plan whose price is far off, such as a
# fleet commuter's at -1.10 EUR per unit SoC, lands at no scale with kp 10).
calibration:
  kp: 10.0
  landing_min_m: 1000.0
  price_scales: [0.6, 0.8, 1.0, 1.2, 1.4]
  refine_steps: [0.1, 0.05]
  kp_factors: [2.0, 4.0]
  # w: the calibrated SoC-reference law pulls to (1 - w) x the plan's SoC reference + w x the
  # training trips' hindsight trajectory (each driven at the constant lambda that lands it; 0: the
  # plan's own). The DP laws keep the DP's trajectory. `tools/tune_landing.py --held-out --blend`
  reference_blend: 0.75
  # An ECMS variant's own kp and reference_blend (phev_comparison.strategies.CONTROLLERS), where the
  # above do not suit it: the preview ECMS decides the engine on the price, and a stiff pull
  # moves that price in the middle of a trip. `tools/tune_landing.py --held-out --controller
  # preview` on the shipped routes' training trips (13 folds): at blend 0.75, kp 2.5 / 4 / 5 /
  # 7.5 / 10 scored 12.02 / 11.86 / 11.89 / 11.85 / 11.95 with 4 / 3 / 1 / 1 / 3 folds outside
  # x_f +- 0.005; at kp 7.5, blend 0 / 0.25 / 0.5 / 0.75 / 1 scored 11.89 / 11.85 / 11.79 /
  # 11.85 / 11.98 with 1 / 0 / 1 / 1 / 2 (docs/tuning/tune_landing_heldout_preview_2026-12-25.txt).
  controllers:
    preview:
      kp: 7.5
      reference_blend: 0.5
