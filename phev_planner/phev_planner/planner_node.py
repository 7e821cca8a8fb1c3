"""planner_node: computes (or loads) a discharge plan at start-up and serves it.

Publishes phev_msgs/DischargePlan on /phev/plan with reliable, transient_local QoS
(depth 1), so an ECMS that starts later still receives it, and serves
/phev/planner/compute_plan (phev_msgs/srv/ComputePlan) to re-plan the rest of the route
from a given position and SoC (approach A after a disturbance, paper Sec. 6). A re-plan
that fails is answered with success = false and the reason; the last good plan stays
published.
"""

import math
import sys
import time

from rclpy.node import Node

from phev_core import topics
from phev_core.errors import InputError
from phev_core.node_support import declare_parameters, run_node
from phev_core.plan import METHOD_BY_ID, load_plan
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_msgs.msg import DischargePlan
from phev_msgs.srv import ComputePlan
from phev_planner.methods import PLANNER_METHODS, compute_plan
from phev_planner.scenario_route import fit_scenario_route

PARAMETERS = (
    ('scenario', '', 'scenario YAML: fit the route to its training trips and plan its SoC window', None, True),
    ('plan_file', '', 'plan bag to load and serve instead of computing one at start-up', None, True),
    ('method', 'detailed', ' | '.join(PLANNER_METHODS) + ': the method computed at start-up', None, True),
    ('vehicle', '', "vehicle YAML ('' = phev_core's Table 1 vehicle)", None, True),
    ('segment_m', 100.0, 'route model segment length', (10.0, 10000.0), True),
    ('soc_points', 400, 'DP SoC grid points M', (10, 5000), True),
)


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        declare_parameters(self, PARAMETERS)
        get = lambda name: self.get_parameter(name).value
        self.model = fit_quasi_static_model(load_vehicle(get('vehicle') or default_vehicle_path()))
        self.soc_points = get('soc_points')
        self.publisher = self.create_publisher(DischargePlan, topics.PLAN.name, topics.PLAN.qos_profile())
        if get('plan_file'):
            self.plan = load_plan(get('plan_file'))
            self.route = self.plan.route
            self.get_logger().info(f"loaded {self.plan.method} plan for {self.plan.route_id} from {get('plan_file')}")
        elif get('scenario'):
            method = get('method')
            if method not in PLANNER_METHODS:
                raise InputError('parameter', 'method', method, f"expected one of {sorted(PLANNER_METHODS)}")
            scenario, fit = fit_scenario_route(get('scenario'), get('segment_m'))
            self.route = fit.model
            self.get_logger().info(f"route {scenario.route_id}: {fit.model.segments} segments; planning {method}")
            self.plan = compute_plan(self.model, self.route, scenario.initial_soc, scenario.final_soc, method,
                                     soc_points=self.soc_points, log=self.get_logger().info)
        else:
            raise InputError('parameter', 'scenario', '', 'give a scenario or a plan_file')
        self.publish(self.plan)
        self.create_service(ComputePlan, topics.COMPUTE_PLAN_SERVICE, self.on_compute_plan)

    def publish(self, plan):
        plan.stamp_ns = self.get_clock().now().nanoseconds
        self.publisher.publish(plan.to_msg(DischargePlan))
        self.get_logger().info(
            f"published {plan.method} plan for {plan.route_id}: {plan.route.segments} segments, "
            f"predicted cost {plan.predicted_cost_eur:.4f} EUR, {plan.size_bytes} bytes")

    def check_request(self, request):
        """The method, route and SoC window of a re-plan request; InputError naming the field."""
        method = METHOD_BY_ID.get(request.method)
        if method is None:
            raise InputError('request', 'method', request.method, f"expected one of {sorted(METHOD_BY_ID)}")
        route_id = request.route_id or self.route.route_id
        if route_id != self.route.route_id:
            raise InputError('request', 'route_id', route_id, f"this planner serves {self.route.route_id!r}")
        v = self.model.vehicle
        for name in ('soc', 'final_soc'):
            value = getattr(request, name)
            if not (math.isfinite(value) and v.soc_min <= value <= v.soc_max):
                raise InputError('request', name, value, f"expected a SoC within the vehicle's window "
                                                         f"[{v.soc_min:g}, {v.soc_max:g}]")
        end = float(self.route.boundaries_m[-1])
        if not (math.isfinite(request.position_m) and 0.0 <= request.position_m < end):
            raise InputError('request', 'position_m', request.position_m, f"not on the route [0, {end:.0f}) m")
        return method

    def on_compute_plan(self, request, response):
        try:
            method = self.check_request(request)
            start = time.perf_counter()
            plan = compute_plan(self.model, self.route, request.soc, request.final_soc, method,
                                soc_points=self.soc_points, log=self.get_logger().info,
                                start_position_m=request.position_m)
        except Exception as error:     # InputError, or a solver failure: answered, never raised
            reason = str(error) if isinstance(error, InputError) else f"planner failed ({type(error).__name__}: {error})"
            self.get_logger().error(f"re-plan failed, keeping the last plan: {reason}")
            response.success, response.message = False, reason
            response.plan = self.plan.to_msg(DischargePlan)
            return response
        self.plan = plan
        self.publish(plan)
        response.success = True
        response.message = (f"re-planned {method} from {plan.route.boundaries_m[0]:.0f} m at SoC {request.soc:.3f} "
                            f"in {time.perf_counter() - start:.2f} s")
        response.plan = plan.to_msg(DischargePlan)
        return response


def main(args=None):
    return run_node('planner_node', __doc__, PARAMETERS, PlannerNode, args)


if __name__ == '__main__':
    sys.exit(main())
