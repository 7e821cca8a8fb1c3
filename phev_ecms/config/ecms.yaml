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
    # engine on/off by a DP over this much of the route ahead, predicted from the plan's
    # route model and the car's own state (0 = none, the paper's ECMS; the comparison's
    # soc_ref_detailed_preview strategy sets 30 s, decision_period_s 1.0 and preview_persist_s 2.0)
    preview_horizon_s: 0.0
    preview_settle_s: 10.0
    preview_persist_s: 0.0         # 0: the predicted speed settles from the start (tools/tune_preview.py)
    upshift_speed_radps: 230.0     # the car's shift schedule, for the preview's gear prediction
    downshift_speed_radps: 110.0
    # CDCS's price of charge: the vehicle's charge-sustaining lambda, not a plan's (another
    # vehicle: `cycle --cycle wltc_class3b --mode cs-lambda --vehicle FILE`)
    cdcs_lambda0: -5.41
    final_soc: 0.30
    command_subscribers: 1       # 2 when a recorder records the run: answer states once both readers match
