"""ecms_node's parameter table (name, default, description, range, read-only), in a module
without rclpy: the library engine and the fleet build the node's ECMS from the same table
without a ROS graph (phev_comparison.run_spec)."""

from phev_ecms.equivalence import CHARGE_SUSTAINING_LAMBDA, LAWS

PARAMETERS = (
    ('strategy', 'soc_reference', ' | '.join(LAWS), None, True),
    ('route_id', '', "accept plans of this route only ('' = any)", None, True),
    ('vehicle', '', "vehicle YAML ('' = phev_core's Table 1 vehicle)", None, True),
    ('kp', 600.0, 'PI proportional gain, EUR per unit SoC per unit SoC error', (0.0, 1e5), True),
    ('ki', 0.3, 'PI integral gain, EUR per unit SoC per (unit SoC x s)', (0.0, 1e4), True),
    ('decision_period_s', 2.0, 'engine on/off decision period (0.5 Hz in the paper)', (0.01, 60.0), True),
    ('preview_horizon_s', 0.0, "engine on/off by a DP over this much of the route ahead, predicted from the plan's "
     "route model and the car's state (0 = none, the paper's ECMS)", (0.0, 600.0), True),
    ('preview_settle_s', 10.0, "the preview's speed settles from the car's own to the route model's in this time",
     (0.1, 600.0), True),
    ('preview_persist_s', 0.0, "the preview's speed goes on at the car's acceleration for this long before it "
     "settles (0 = it settles from the start)", (0.0, 60.0), True),
    ('upshift_speed_radps', 230.0, "the gearbox's upshift engine speed (the preview's gear prediction)",
     (1.0, 2000.0), True),
    ('downshift_speed_radps', 110.0, "the gearbox's downshift engine speed (the preview's gear prediction)",
     (1.0, 2000.0), True),
    ('cdcs_lambda0', CHARGE_SUSTAINING_LAMBDA, "CDCS's charge-sustaining price of charge (the vehicle's, not a "
     "plan's), EUR per unit SoC", (-1000.0, 0.0), True),
    ('final_soc', 0.30, 'x_f of CDCS when no plan gives one', (0.0, 1.0), True),
    ('plan_wait_s', 10.0, 'wait this long for a plan before answering states with CDCS (flagged)', (0.0, 3600.0), True),
    ('command_subscribers', 1, 'command readers to be matched before states are taken: the plant, plus 1 for a '
     'recorder', (1, 16), True),
)
