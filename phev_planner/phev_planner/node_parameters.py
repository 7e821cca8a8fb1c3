"""planner_node's parameter table (name, default, description, range, read-only), in a
module without rclpy: the library engine reads the node's defaults from it without a ROS
graph (phev_comparison.library_engine)."""

from phev_planner.methods import PLANNER_METHODS

PARAMETERS = (
    ('scenario', '', 'scenario YAML: fit the route to its training trips and plan its SoC window', None, True),
    ('plan_file', '', 'plan bag to load and serve instead of computing one at start-up', None, True),
    ('fleet', '', "a fleet's folder (phev_fleet): serve its plan store, stored plans or computed on a miss",
     None, True),
    ('route_id', '', 'with fleet: the commuter (c000123) whose plan the topic carries', None, True),
    ('method', 'detailed', ' | '.join(PLANNER_METHODS) + ': the method computed at start-up', None, True),
    ('vehicle', '', "vehicle YAML ('' = phev_core's Table 1 vehicle)", None, True),
    ('segment_m', 100.0, 'route model segment length', (10.0, 10000.0), True),
    ('soc_points', 400, 'DP SoC grid points M', (10, 5000), True),
)
