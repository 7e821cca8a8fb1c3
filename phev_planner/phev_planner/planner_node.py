"""planner_node: computes (or loads) a discharge plan at start-up and serves it.

Publishes phev_msgs/DischargePlan on /phev/plan with reliable, transient_local QoS
(depth 1), so an ECMS that starts later still receives it, and serves
/phev/planner/compute_plan (phev_msgs/srv/ComputePlan) to re-plan the rest of the route
from a given position and SoC (approach A after a disturbance, paper Sec. 6). A re-plan
that fails is answered with success = false and the reason; the last good plan stays
published.

Plan server for a fleet (``fleet`` = a folder made by phev_fleet's fleet_synth/fleet_plan,
``route_id`` = the commuter this node publishes for): the latched topic carries that
commuter's stored plan, and the service answers for any commuter of the fleet: a request
at position 0 with soc = final_soc = 0 (or the commuter's own scenario window) returns the
commuter's stored plan of that method, computing and storing it on a miss; any other
request re-plans on that commuter's route. Only re-plans of the node's own route replace
the published plan.
"""

import math
import sys
import time

from pathlib import Path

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
from phev_planner.node_parameters import PARAMETERS



class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        declare_parameters(self, PARAMETERS)
        get = lambda name: self.get_parameter(name).value
        self.model = fit_quasi_static_model(load_vehicle(get('vehicle') or default_vehicle_path()))
        self.soc_points = get('soc_points')
        self.publisher = self.create_publisher(DischargePlan, topics.PLAN.name, topics.PLAN.qos_profile())
        self.fleet = Path(get('fleet')) if get('fleet') else None
        if self.fleet:
            from phev_planner.plan_store import stored_or_computed_plan

            method = self.start_method(get('method'))
            if not get('route_id'):
                raise InputError('parameter', 'route_id', '', "with fleet, name the commuter to publish for")
            if not self.fleet.is_dir():
                raise InputError('parameter', 'fleet', str(self.fleet), 'no such folder')
            self.plan, computed = stored_or_computed_plan(self.fleet, get('route_id'), method, self.model,
                                                          self.soc_points, self.get_logger().info)
            self.route = self.plan.route
            self.get_logger().info(f"fleet {self.fleet}: {'computed and stored' if computed else 'stored'} "
                                   f"{method} plan of {self.plan.route_id}")
        elif get('plan_file'):
            self.plan = load_plan(get('plan_file'))
            self.route = self.plan.route
            self.get_logger().info(f"loaded {self.plan.method} plan for {self.plan.route_id} from {get('plan_file')}")
        elif get('scenario'):
            # the route fit's cvxpy is imported only here: a node serving a plan file or a
            # fleet's store starts 0.9 s sooner without it
            from phev_planner.scenario_route import fit_scenario_route

            method = self.start_method(get('method'))
            scenario, fit = fit_scenario_route(get('scenario'), get('segment_m'))
            self.route = fit.model
            self.get_logger().info(f"route {scenario.route_id}: {fit.model.segments} segments; planning {method}")
            self.plan = compute_plan(self.model, self.route, scenario.initial_soc, scenario.final_soc, method,
                                     soc_points=self.soc_points, log=self.get_logger().info)
        else:
            raise InputError('parameter', 'scenario', '', 'give a scenario or a plan_file')
        self.publish(self.plan)
        self.create_service(ComputePlan, topics.COMPUTE_PLAN_SERVICE, self.on_compute_plan)

    @staticmethod
    def start_method(method):
        if method not in PLANNER_METHODS:
            raise InputError('parameter', 'method', method, f"expected one of {sorted(PLANNER_METHODS)}")
        return method

    def publish(self, plan):
        plan.stamp_ns = self.get_clock().now().nanoseconds
        self.publisher.publish(plan.to_msg(DischargePlan))
        self.get_logger().info(
            f"published {plan.method} plan for {plan.route_id}: {plan.route.segments} segments, "
            f"predicted cost {plan.predicted_cost_eur:.4f} EUR, {plan.size_bytes} bytes")

    @staticmethod
    def request_method(request):
        method = METHOD_BY_ID.get(request.method)
        if method is None:
            raise InputError('request', 'method', request.method, f"expected one of {sorted(METHOD_BY_ID)}")
        return method

    def check_request(self, request, route):
        """The method of a request on ``route`` with its SoC window; InputError naming the field."""
        method = self.request_method(request)
        v = self.model.vehicle
        for name in ('soc', 'final_soc'):
            value = getattr(request, name)
            if not (math.isfinite(value) and v.soc_min <= value <= v.soc_max):
                raise InputError('request', name, value, f"expected a SoC within the vehicle's window "
                                                         f"[{v.soc_min:g}, {v.soc_max:g}]")
        end = float(route.boundaries_m[-1])
        if not (math.isfinite(request.position_m) and 0.0 <= request.position_m < end):
            raise InputError('request', 'position_m', request.position_m, f"not on the route [0, {end:.0f}) m")
        return method

    def answer(self, request):
        """(plan, message, publish): the plan a request asks for, and whether it replaces the published one."""
        route_id = request.route_id or self.route.route_id
        if self.fleet is None and route_id != self.route.route_id:
            raise InputError('request', 'route_id', route_id, f"this planner serves {self.route.route_id!r}")
        route = self.route
        # the store is read for another commuter, or at the route's start (a request for the
        # stored plan); a re-plan of this node's own route from mid-route needs none of it
        if self.fleet is not None and (route_id != self.route.route_id or request.position_m == 0.0):
            from phev_planner.plan_store import stored_or_computed_plan

            method = self.request_method(request)
            stored, computed = stored_or_computed_plan(self.fleet, route_id, method, self.model, self.soc_points,
                                                       self.get_logger().info)
            window = (request.soc, request.final_soc) in ((0.0, 0.0), (stored.initial_soc, stored.final_soc))
            if request.position_m == 0.0 and window:
                return stored, (f"{'computed and stored' if computed else 'stored'} {method} plan of "
                                f"{route_id} ({self.fleet})"), False
            if route_id != self.route.route_id:
                route = stored.route
        method = self.check_request(request, route)
        start = time.perf_counter()
        plan = compute_plan(self.model, route, request.soc, request.final_soc, method,
                            soc_points=self.soc_points, log=self.get_logger().info,
                            start_position_m=request.position_m)
        return plan, (f"re-planned {method} for {route_id} from {plan.route.boundaries_m[0]:.0f} m at SoC "
                      f"{request.soc:.3f} in {time.perf_counter() - start:.2f} s"), route is self.route

    def on_compute_plan(self, request, response):
        try:
            plan, message, publish = self.answer(request)
        except Exception as error:     # InputError, or a solver failure: answered, never raised
            reason = (str(error) if isinstance(error, InputError)
                      else f"planner failed ({type(error).__name__}: {error})")
            self.get_logger().error(f"plan request failed, keeping the last plan: {reason}")
            response.success, response.message = False, reason
            response.plan = self.plan.to_msg(DischargePlan)
            return response
        if publish:
            self.plan = plan
            self.publish(plan)
        response.success, response.message = True, message
        response.plan = plan.to_msg(DischargePlan)
        return response


def main(args=None):
    return run_node('planner_node', __doc__, PARAMETERS, PlannerNode, args)


if __name__ == '__main__':
    sys.exit(main())
