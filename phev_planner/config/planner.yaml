# Parameters of planner_node (ros2 run phev_planner planner_node --ros-args --params-file ...)
planner:
  ros__parameters:
    scenario: ""          # scenario YAML; or plan_file
    plan_file: ""         # plan bag written by `ros2 run phev_planner plan`
    fleet: ""             # or a fleet folder (phev_fleet): serve its plan store ...
    route_id: ""          # ... publishing the plan of this commuter (c000123)
    method: detailed      # detailed | simplified | dp
    vehicle: ""           # "" = phev_core's Table 1 vehicle
    segment_m: 100.0
    soc_points: 400
