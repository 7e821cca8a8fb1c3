# Parameters shared by the commute runner (ros2 run phev_bringup commute) and
# launch/commute.launch.py. Node names as in the nodes: planner, ecms, plant.
planner:
  ros__parameters:
    method: detailed
    segment_m: 100.0
    soc_points: 400
ecms:
  ros__parameters:
    strategy: soc_reference
    # PI gains, the same for the SoC-reference and CDCS laws; tuned on the hilly_cd
    # training trips with tools/tune_ecms.py (docs/architecture.md "ECMS")
    kp: 600.0
    ki: 0.3
    decision_period_s: 2.0
plant:
  ros__parameters:
    mode: lockstep
    command_timeout_s: 1.0
