# Parameters of ecms_node (ros2 run phev_ecms ecms_node --ros-args --params-file ...)
# PI gains in our units (EUR per unit SoC per unit SoC error, and per unit SoC x s), the
# same for the SoC-reference and CDCS laws as in the paper; tuned on the hilly_cd training
# trips with tools/tune_ecms.py (see docs/architecture.md "ECMS").
ecms:
  ros__parameters:
    strategy: soc_reference      # soc_reference | cost_to_go | cost_to_go_pi | cdcs
    route_id: ""                 # "" accepts any route's plan
    vehicle: ""
    kp: 600.0
    ki: 0.3
    # the start penalty delta is the vehicle's restart fuel at the fuel price (not a parameter)
    decision_period_s: 2.0
    cdcs_lambda0: -4.6           # lambda0 of the detailed plans on the real routes (-4.4..-4.7)
    final_soc: 0.30
    command_subscribers: 1       # 2 when a recorder records the run: answer states once both readers match
