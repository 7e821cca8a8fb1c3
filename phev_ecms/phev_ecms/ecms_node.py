"""ecms_node: the on-line controller at 100 Hz (paper Sec. 5.1).

Subscribes /phev/plan (reliable, transient_local: a plan published before this node
started still arrives) and /phev/plant/state; answers every state on /phev/ecms/command
with the same stamp and step, the equivalence factor used, the strategy and a fallback
flag. Time is the state's stamp, so the node works alike in lockstep (sim time) and
realtime.

Start: the command publisher is created once the node has a usable plan (or, for CDCS,
at once), and the state subscription once that publisher has matched
``command_subscribers`` readers (the plant, plus a recorder); a plant waiting for its
state subscribers starts its trip only then, so the plan is used from the first step in
any start order and every command reaches the recorder too (a command published before
the publisher had matched a late reader would be lost to it: volatile QoS). Without a usable plan after ``plan_wait_s``
(none, another route, the wrong method, a malformed plan: refused with the reason) it
answers with CDCS, flags every command and logs once, and switches to the plan when a
valid one arrives; a later bad plan is refused and the last valid one kept. A state with NaN or out-of-range fields, or
older than the last
one, is answered with a safe command (the last valid one, or the engine alone meeting the
demand within its limits) and flagged. It never stops answering states.
"""

import math
import sys

from rclpy.clock import Clock as SteadyClock, ClockType
from rclpy.node import Node

from phev_core import topics
from phev_core.errors import InputError
from phev_core.node_support import ArrivalGaps, declare_parameters, run_node
from phev_core.plan import plan_from_msg
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.controller import EcmsController
from phev_ecms.ecms import ECMS
from phev_ecms.equivalence import FALLBACK_LAW, LAWS, LawSettings, plan_refusal, route_refusal
from phev_ecms.node_parameters import PARAMETERS
from phev_msgs.msg import DischargePlan, PlantState, PowertrainCommand, TripInfo



def state_problem(msg, gears):
    """Why a state cannot be used, or None."""
    for name in ('position_m', 'speed_mps', 'soc', 'wheel_torque_demand_nm', 'motor_speed_radps'):
        value = getattr(msg, name)
        if not math.isfinite(value):
            return f'{name} = {value}'
    if not 0.0 <= msg.soc <= 1.0:
        return f'soc = {msg.soc} outside [0, 1]'
    if not 0.0 <= msg.speed_mps <= 100.0:
        return f'speed_mps = {msg.speed_mps} outside [0, 100]'
    if not 1 <= msg.gear <= gears:
        return f'gear = {msg.gear} outside 1..{gears}'
    return None


class EcmsNode(Node):
    def __init__(self, **kwargs):
        super().__init__('ecms', **kwargs)
        declare_parameters(self, PARAMETERS)
        get = lambda name: self.get_parameter(name).value
        self.strategy = get('strategy')
        if self.strategy not in LAWS:
            raise InputError('parameter', 'strategy', self.strategy, f"expected one of {sorted(LAWS)}")
        self.law = LAWS[self.strategy]
        self.route_id = get('route_id')
        self.kp, self.ki = get('kp'), get('ki')
        self.settings = LawSettings(kp=self.kp, ki=self.ki, lambda0=get('cdcs_lambda0'), final_soc=get('final_soc'))
        self.model = fit_quasi_static_model(load_vehicle(get('vehicle') or default_vehicle_path()))
        self.gears = len(self.model.vehicle.gear_ratios)
        self.soc_window = (self.model.vehicle.soc_min, self.model.vehicle.soc_max)
        self.ecms = ECMS.from_parameters(self.model, get)
        self.plan = None
        self.fallback_reason = '' if self.law is FALLBACK_LAW else 'no plan received yet'
        self.controller = EcmsController(self.ecms, FALLBACK_LAW.from_plan(None, self.settings))
        self.logged = set()
        self.last_stamp = None
        self.last_command = None
        self.states = 0
        self.invalid_states = 0             # answered with a safe command (counted: warned once per kind)
        self.failed_states = 0
        self.last_odometer = 0.0
        self.state_gaps = ArrivalGaps()     # the longest wait between two states, for the log at the end
        # The command publisher is created when the node is ready (its plan received, or
        # plan_wait_s passed): a plant starts its trip only when it sees a publisher, so the
        # first state is answered with the plan, whatever the start order of the nodes.
        self.command_pub = None
        self.create_subscription(DischargePlan, topics.PLAN.name, self.on_plan, topics.PLAN.qos_profile())
        self.trip_route = ''               # the route of the trip the plant replays (its latched TripInfo)
        self.trip_name = ''
        self.create_subscription(TripInfo, topics.TRIP.name, self.on_trip, topics.TRIP.qos_profile())
        self.steady = SteadyClock(clock_type=ClockType.STEADY_TIME)
        self.match_timer = None
        self.out = PowertrainCommand()
        self.get_logger().info(f"strategy {self.strategy}, kp {self.kp}, ki {self.ki}")
        if self.law is FALLBACK_LAW:
            self.become_ready()
        else:
            self.plan_timer = self.create_timer(get('plan_wait_s'), self.on_plan_wait, clock=self.steady)

    def become_ready(self):
        if self.command_pub is None:
            # on sim time the stack runs in lockstep (as fast as it can): a deep history
            lockstep = self.get_parameter('use_sim_time').value
            self.command_pub = self.create_publisher(PowertrainCommand, topics.COMMAND.name, topics.COMMAND.qos_profile(
                depth=topics.stream_depth(topics.COMMAND, lockstep)))
            self.match_timer = self.create_timer(0.01, self.subscribe_states_when_matched, clock=self.steady)

    def subscribe_states_when_matched(self):
        if self.command_pub.get_subscription_count() >= self.get_parameter('command_subscribers').value:
            self.match_timer.cancel()
            self.create_subscription(PlantState, topics.STATE.name, self.on_state, topics.STATE.qos_profile())

    def on_plan_wait(self):
        self.plan_timer.cancel()
        if self.command_pub is None:
            self.log_once(f"no usable plan after {self.get_parameter('plan_wait_s').value:g} s "
                          f"({self.fallback_reason}): answering with CDCS, flagged")
            self.become_ready()

    def log_once(self, text, key=None):
        """Warn of ``text`` once per ``key`` (the text itself by default): a problem that
        recurs every state (its values in the text) must not flood the log, whose pipe,
        when nobody reads it, would block the node."""
        key = text if key is None else key
        if key not in self.logged:
            self.logged.add(key)
            self.get_logger().warn(text)

    def on_plan(self, msg):
        try:
            plan = plan_from_msg(msg, self.soc_window)
        except InputError as error:
            keeping = 'keeping the last valid plan' if self.plan is not None else 'running CDCS'
            self.log_once(f"plan refused ({keeping}): {error}")
            return
        reason = self.route_refusal(plan) or plan_refusal(self.law, plan)
        if reason is not None:
            if self.plan is None:
                self.fallback_reason = reason
            self.log_once(f"{reason}: {'keeping the last valid plan' if self.plan is not None else 'running CDCS'}")
            return
        try:
            law = self.law.from_plan(plan, self.settings)
        except (ValueError, IndexError) as error:      # validated plans build; say so if one does not
            self.log_once(f"plan refused: {self.strategy} cannot be built from it ({error})")
            return
        self.plan = plan
        self.controller = EcmsController(self.ecms, law)
        self.fallback_reason = ''
        self.get_logger().info(f"using {plan.method} plan for {plan.route_id} ({plan.route.segments} segments)")
        self.become_ready()

    def route_refusal(self, plan):
        """Why ``plan`` is of another route than this node's route_id parameter, or than the
        trip the plant replays (its TripInfo); None when it is not (or a route is unknown)."""
        if self.route_id and plan.route_id != self.route_id:
            return f"plan for route {plan.route_id!r}, not {self.route_id!r} (route_id parameter)"
        return route_refusal(plan, self.trip_route)

    def on_trip(self, msg):
        if self.trip_name and msg.trip_name != self.trip_name:
            # another trip (the node was left running): its route position, integral,
            # engine state and clock start afresh, not where the last trip ended
            self.controller.reset()
            self.last_stamp, self.last_command = None, None
            self.get_logger().info(f"new trip {msg.trip_name} (after {self.trip_name}): the controller starts afresh")
        self.trip_name = msg.trip_name
        self.trip_route = msg.route_id
        if not msg.route_id:
            self.log_once(f"the plant's trip {msg.trip_name} has no route id: the plan's route cannot be checked")
            return
        if self.plan is not None:
            reason = self.route_refusal(self.plan)
            if reason is not None:              # the plan came first: drop it, every command from now flagged
                self.plan = None
                self.fallback_reason = reason
                self.controller = EcmsController(self.ecms, FALLBACK_LAW.from_plan(None, self.settings))
                self.log_once(f"{reason}: running CDCS")

    def on_state(self, msg):       # subscribed once ready (subscribe_states_when_matched)
        self.states += 1
        self.state_gaps.arrived(msg.step)
        self.last_odometer = msg.position_m
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        problem = state_problem(msg, self.gears)
        if problem is None and self.last_stamp is not None and stamp < self.last_stamp:
            problem = f'stamp {stamp:.3f} s older than the last state ({self.last_stamp:.3f} s)'
        out = self.out
        out.header = msg.header
        out.step = msg.step
        strategy_id = FALLBACK_LAW.strategy_id if self.fallback_reason else self.law.strategy_id
        if problem is not None:
            self.invalid_states += 1
            self.log_once(f"invalid state answered with a safe command: {problem} (further such states are "
                          f"counted, not logged)", key=('invalid state', problem.split()[0]))
            engine_on, engine, motor, lam = self.safe_command(msg)
            out.fallback, out.fallback_reason = True, f'invalid state: {problem}'
        else:
            self.last_stamp = stamp
            try:
                command = self.controller(msg, time_s=stamp)
                engine_on, engine, motor = command.engine_on, command.engine_torque_nm, command.motor_torque_nm
                lam = self.controller.last_lambda
                problem = None if all(math.isfinite(x) for x in (engine, motor, lam)) else 'non-finite command'
            except Exception as error:    # never let a callback die: answer safely, say why
                problem = f"{type(error).__name__}: {error}"
            if problem is None:
                self.last_command = (engine_on, engine, motor, lam)
                out.fallback, out.fallback_reason = bool(self.fallback_reason), self.fallback_reason
            else:
                self.failed_states += 1
                self.log_once(f"controller failed, answered with a safe command: {problem} (further failures "
                              f"are counted, not logged)", key=('controller failed', problem.split(':')[0]))
                engine_on, engine, motor, lam = self.safe_command(msg)
                out.fallback, out.fallback_reason = True, f'controller failed: {problem}'
        out.strategy = strategy_id
        out.engine_on = bool(engine_on)
        out.engine_torque_reference_nm = float(engine)
        out.motor_torque_reference_nm = float(motor)
        out.equivalence_factor = float(lam)
        self.command_pub.publish(out)

    def close(self):
        gaps = self.state_gaps
        if self.states:
            law = self.controller.law
            where = ''
            if law.locates_by_gps:          # say where the GPS put the car on the plan's route
                where = (f"; the last state at route position {law.route_position:.0f} m (odometer "
                         f"{self.last_odometer:.0f} m)")
            self.get_logger().info(f"answered {self.states} states; the longest wait between two was "
                                   f"{gaps.longest_s * 1e3:.1f} ms (before step {gaps.longest_label}){where}")
            if self.invalid_states or self.failed_states:
                self.get_logger().warn(f"{self.invalid_states} invalid states and {self.failed_states} controller "
                                       f"failures were answered with a safe command")

    def safe_command(self, msg):
        """The last valid command, or the engine alone meeting the demand."""
        if self.last_command is not None:
            return self.last_command
        finite = lambda value: value if math.isfinite(value) else 0.0
        return (*self.ecms.engine_only(finite(msg.wheel_torque_demand_nm), finite(msg.motor_speed_radps), msg.gear),
                0.0)


def main(args=None):
    return run_node('ecms_node', __doc__, PARAMETERS, EcmsNode, args)


if __name__ == '__main__':
    sys.exit(main())
