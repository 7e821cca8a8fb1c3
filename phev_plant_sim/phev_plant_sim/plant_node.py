"""plant_node: replays a trip bag through the forward plant and serves it over ROS 2.

Publishes phev_msgs/PlantState on /phev/plant/state at 100 Hz and consumes
phev_msgs/PowertrainCommand on /phev/ecms/command, in one of two modes:

- lockstep: sim time. The node publishes /clock and the state of step k, waits for the
  command answering step k (same ``step``), integrates to k+1 and publishes again. A
  command for an older step is stale (ignored, flagged); no answer within
  ``command_timeout_s`` of wall time makes the plant go on with its limp-home rule
  (flagged). Deterministic: the same inputs give the same states, bit for bit.
- realtime: wall clock, on absolute deadlines: state k is due at start + k * 10 ms and
  carries that time as its stamp. A 100 Hz timer on the same grid integrates the last step
  with the latest command held (zero-order hold) and publishes the next state; a tick
  that comes late publishes every state that is due by then (a late step is caught up,
  never skipped, and the clock never stretches). A command older than
  ``command_timeout_s``, or none, is a fault (flagged, limp-home rule). At the end the
  node logs the steps, the mean period of the publish times, the lateness of each state
  behind its deadline (median, p99, max) and the overruns (states published a whole
  period or more late).

Both modes start when a controller is ready: a node that publishes on the command topic
(the ECMS creates its publisher once it has its plan) and subscribes to the states, that
subscription matched (whatever else listens: a bag recorder or Foxglove started first
does not start the trip before the controller hears it), and, with ``state_subscribers``
= 2, a recorder matched on the state topic and present on the command topic (so that a bag has the trip from step 0:
discovery of a late
participant can take seconds, and a fast lockstep run would be far along by then).

The last state has trip_finished = true; then the node stops spinning and exits.
"""

import sys
import time

from rclpy.task import Future
from rclpy.node import Node
from rclpy.clock import Clock as SteadyClock, ClockType
from rosgraph_msgs.msg import Clock

from phev_core import topics
from phev_core.command import command_from_msg
from phev_core.errors import InputError
from phev_core.scenario import route_of_trip_bag
from phev_core.node_support import declare_parameters, run_node, spin_slices
from phev_core.trip import trip_segment, with_jam
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_msgs.msg import PlantState, PowertrainCommand, TripInfo
from phev_plant_sim import plant_core as core
from phev_plant_sim.plant import FAULT_COMMAND_STALE, FAULT_COMMAND_TIMEOUT, Plant, PlantConfig

# PlantState fields and the plant state slots they come from, split by type once
_FLOAT_FIELDS = tuple((name, slot) for name, slot in core.SNAPSHOT_SLOTS.items() if name not in core.FIELD_KINDS)
_INT_FIELDS = tuple((name, slot) for name, slot in core.SNAPSHOT_SLOTS.items() if core.FIELD_KINDS.get(name) is int)


# Longest wait, once the controller subscribes to the states, for the state publisher to
# match every subscriber the graph shows (discovery precedes matching by milliseconds).
START_MATCH_WAIT_S = 2.0
# A trip with more than this share of its steps driven without a valid command (stale:
# answering another step, or none in time) is a failed run: its result is not the
# controller's (another controller or plant on the domain, a controller that hung).
MAX_UNANSWERED_SHARE = 0.05


def state_to_msg(plant, stamp_ns, msg):
    """Fill the re-used PlantState ``msg`` with the plant's state at step k (straight from
    its state array: no snapshot object per step)."""
    values = plant.state.tolist()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    k = int(values[core.S_K])
    msg.step = k
    for name, slot in _FLOAT_FIELDS:
        setattr(msg, name, values[slot])
    for name, slot in _INT_FIELDS:
        setattr(msg, name, int(values[slot]))
    msg.engine_on = values[core.S_ENGINE_ON] != 0.0
    msg.trip_finished = k >= plant.steps - 1
    return msg


# name, default, description, (low, high) or None, read-only
PARAMETERS = (
    ('trip_bag', '', 'trip bag (rosbag2 MCAP directory) to replay', None, True),
    ('route_id', '', "route of the trip, published on the trip topic ('' = the route_id of the scenario.yaml "
     "in the trip bag's folder, when it lists the trip)", None, True),
    ('vehicle', '', "vehicle YAML ('' = phev_core's Table 1 vehicle)", None, True),
    ('mode', 'lockstep', 'lockstep (sim time, waits for each command) or realtime (100 Hz timer, ZOH)', None, True),
    ('initial_soc', 0.85, 'SoC at the start of the trip', (0.0, 1.0), True),
    ('max_duration_s', 0.0, 'replay only the first seconds of the trip (0 = all)', (0.0, 1e6), True),
    ('command_timeout_s', 1.0, 'lockstep: wall time to wait for a command; realtime: oldest usable command',
     (0.001, 60.0), False),
    ('standstill_position_m', -1.0, 'disturbance: stand still at the slowest point within 300 m of here (-1 = none)',
     (-1.0, 1e7), True),
    ('standstill_duration_s', 0.0, 'disturbance: how long the car stands still there', (0.0, 86400.0), True),
    ('standstill_aux_power_w', 0.0, 'disturbance: extra auxiliary load while it stands (e.g. climate control)',
     (0.0, 20000.0), True),
    ('state_subscribers', 1, 'subscribers to wait for before step 0: the controller, plus 1 for a recorder '
     '(it then also waits for the recorder on the command topic)', (1, 16), True),
)


class PlantNode(Node):
    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        declare_parameters(self, PARAMETERS)
        get = lambda name: self.get_parameter(name).value
        self.mode = get('mode')
        if self.mode not in ('lockstep', 'realtime'):
            raise InputError('parameter', 'mode', self.mode, "expected 'lockstep' or 'realtime'")
        if not get('trip_bag'):
            raise InputError('parameter', 'trip_bag', '', 'no trip bag given')
        vehicle = load_vehicle(get('vehicle') or default_vehicle_path())
        if not vehicle.soc_min <= get('initial_soc') <= vehicle.soc_max:
            raise InputError('parameter', 'initial_soc', get('initial_soc'),
                             f"outside the vehicle's SoC window battery.soc_min..soc_max = "
                             f"{vehicle.soc_min}..{vehicle.soc_max}")
        trip = trip_segment(read_trip_bag(get('trip_bag')), get('max_duration_s'))
        extra_aux, self.jam = None, None
        if get('standstill_position_m') >= 0 and get('standstill_duration_s') > 0:
            trip, self.jam, extra_aux = with_jam(trip, get('standstill_position_m'), get('standstill_duration_s'),
                                                 get('standstill_aux_power_w'))
            self.get_logger().info(f"disturbance: standstill of {get('standstill_duration_s'):.0f} s at "
                                   f"{self.jam[2]:.0f} m (t = {self.jam[0]:.0f} s) with "
                                   f"{get('standstill_aux_power_w'):.0f} W extra aux load")
        self.plant = Plant(vehicle, trip, PlantConfig(initial_soc=get('initial_soc'), extra_aux=extra_aux))
        # load (or, on a fresh machine, compile) the compiled step now, not on the first state
        core.plant_step(self.plant.state.copy(), self.plant.data, self.plant.road_data, True, False, 0.0, 0.0, 0)
        self.dt_ns = int(round(self.plant.config.dt * 1e9))
        self.done = False
        # completed at the end of the trip: executor.spin_until_future_complete(node.finished)
        # keeps the event loop in the executor (one Python call per callback, not per event)
        self.finished = Future()
        self.pending_faults = 0
        self.stale_commands = 0
        self.timeouts = 0
        self.unanswered_steps = 0       # steps integrated with a stale or missing command
        self.other_plants = set()       # other plants that drove beside this one
        self.plants_seen_last = set()   # other state publishers at the last check of the graph
        self.stopped_at = None
        # per check of the graph (every second): commands in, states out and faulted steps
        # since the last one, so that another plant's effect can be told from its ghost
        self.commands_received, self.states_published, self.counted = 0, 0, (0, 0, 0)

        self.command_topic = self.resolve_topic_name(topics.COMMAND.name)
        self.state_topic = self.resolve_topic_name(topics.STATE.name)
        self.listening_since = None
        self.state_pub = self.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile(
            depth=topics.stream_depth(topics.STATE, lockstep=self.mode == 'lockstep')))
        self.create_subscription(PowertrainCommand, topics.COMMAND.name, self.on_command, topics.COMMAND.qos_profile())
        # what the controller checks its plan against, latched before the first state
        info = TripInfo(trip_name=trip.name, route_id=get('route_id') or route_of_trip_bag(get('trip_bag')),
                        length_m=float(trip.length_m), duration_s=float(trip.duration_s), source=str(get('trip_bag')))
        info.header.frame_id = 'base_link'
        self.trip_pub = self.create_publisher(TripInfo, topics.TRIP.name, topics.TRIP.qos_profile())
        self.trip_pub.publish(info)
        self.get_logger().info(
            f"replaying {trip.name} of route {info.route_id or '(unknown)'} ({trip.length_m / 1000:.2f} km, "
            f"{trip.duration_s:.0f} s, "
            f"{self.plant.steps} steps) in {self.mode} mode from SoC {get('initial_soc'):.3f}")
        self.state_msg, self.clock_msg = PlantState(), Clock()   # re-used: message __init__ is costly
        self.state_msg.header.frame_id = 'base_link'
        self.started = False
        self.waiting_since = time.monotonic()
        self.latest = None
        self.latest_time = None
        self.timer = None
        self.ticks = 0
        self.published_ns = []          # realtime: per state, its monotonic publish time
        if self.mode == 'lockstep':
            # The plant is the sim-time source: it stamps from its step count and does not
            # subscribe to its own /clock (use_sim_time stays off for this node).
            self.clock_pub = self.create_publisher(Clock, topics.CLOCK.name, topics.CLOCK.depth)
        # Both modes start once a controller is ready (see check_timeout); on the steady
        # clock: sim time only moves when this node publishes /clock.
        self.timeout_timer = self.create_timer(0.05, self.check_timeout,
                                               clock=SteadyClock(clock_type=ClockType.STEADY_TIME))

    def run_to_end(self, executor, timeout_sec=None, stop=None):
        """Drive a lockstep trip on ``executor`` (this node already added): the start
        handshake with spin_once (it runs on the node's steady-clock timer), then the
        executor's own loop until the last state. Returns the wall time after the start."""
        if self.mode != 'lockstep':
            raise ValueError('run_to_end drives lockstep mode only')
        while not self.started:
            executor.spin_once(timeout_sec=0.05)
        start = time.monotonic()
        spin_slices(executor, context=self.context, done=self.finished, stop=stop,
                    until=None if timeout_sec is None else lambda: time.monotonic() - start > timeout_sec)
        return time.monotonic() - start

    # --- both modes -----------------------------------------------------------------
    def publish_state(self):
        step = self.plant.k
        self.states_published += 1
        if self.mode == 'lockstep':
            stamp = step * self.dt_ns
            if self.clock_pub.get_subscription_count():      # nobody on sim time: skip /clock
                self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = divmod(stamp, 1_000_000_000)
                self.clock_pub.publish(self.clock_msg)
        else:
            stamp = self.stamp0_ns + step * self.dt_ns          # the state's deadline on the wall clock
        msg = state_to_msg(self.plant, stamp, self.state_msg)
        self.state_pub.publish(msg)
        if msg.trip_finished:
            self.finish()

    def finish(self):
        if not self.done and self.mode == 'realtime':
            self.get_logger().info(realtime_summary(self.published_ns, self.deadline0_ns, self.dt_ns))
        if not self.done:
            result = self.plant.result()
            self.get_logger().info(
                f"trip finished: {result.distance_m / 1000:.2f} km, fuel {result.fuel_kg:.3f} kg, "
                f"final SoC {result.final_soc:.3f}, {result.ah_throughput:.2f} Ah, speed RMS error "
                f"{result.speed_rms_error_mps * 3.6:.2f} km/h, {result.fault_steps} steps with faults "
                f"({self.stale_commands} stale commands, {self.timeouts} timeouts)")
        self.done = True
        if not self.finished.done():
            self.finished.set_result(True)

    def close(self):
        """Before the process exits: let the subscribers acknowledge the last states (a
        reliable message still in the writer's queue would be lost with the process)."""
        from rclpy.duration import Duration

        self.state_pub.wait_for_all_acked(Duration(seconds=2.0))

    def integrate(self, command, faults=0):
        if (faults | self.pending_faults) & (FAULT_COMMAND_STALE | FAULT_COMMAND_TIMEOUT):
            self.unanswered_steps += 1
        self.plant.step(command, faults | self.pending_faults)
        self.pending_faults = 0

    def failure(self):
        """Why the trip as driven is not the controller's run (None: it is): another node
        published states on this plant's topic during the trip (the controller answered
        both, a recorder mixed both into one bag), or more than MAX_UNANSWERED_SHARE of its
        steps were driven on a stale or missing command."""
        steps = max(1, self.plant.k)
        if self.other_plants:
            return (f"stopped at step {self.stopped_at} of {self.plant.steps}: another node publishes on "
                    f"{self.state_topic} ({', '.join(sorted(self.other_plants))}), so the controller answers its "
                    f"states as well as this plant's and a recorder's bag holds both; another plant left running on "
                    f"ROS domain {self.context.get_domain_id()}?")
        if self.unanswered_steps <= MAX_UNANSWERED_SHARE * steps:
            return None
        publishers = lambda topic: sorted(self.publisher_names(topic))
        plants = publishers(self.state_topic)
        return (f"{self.unanswered_steps} of {steps} steps had a stale or no command "
                f"({self.stale_commands} stale commands, {self.timeouts} timeouts; at most "
                f"{MAX_UNANSWERED_SHARE:.0%} are tolerated): the run is not the controller's. Publishers on "
                f"{self.command_topic}: {', '.join(publishers(self.command_topic)) or 'none'}"
                + (f"; on {self.state_topic}: {', '.join(plants)}" if len(plants) > 1 else '')
                + f"; another controller or plant on ROS domain {self.context.get_domain_id()}?")

    # --- lockstep -------------------------------------------------------------------
    def on_command(self, msg):
        if self.done or not self.started:
            return
        self.commands_received += 1
        if self.mode == 'realtime':
            self.latest, self.latest_time = msg, time.monotonic()
            return
        if msg.step != self.plant.k:
            self.stale_commands += 1
            self.pending_faults |= FAULT_COMMAND_STALE
            return
        self.integrate(command_from_msg(msg))
        self.waiting_since = time.monotonic()
        self.publish_state()

    def check_timeout(self):
        if self.done:
            return
        if not self.started:
            # start once a controller listens and answers: a first state sent before the
            # subscriber is matched would be lost (volatile QoS), and the ECMS creates its
            # command publisher only when it is ready (its plan received), so the first
            # state is already answered with the plan
            wanted = self.get_parameter('state_subscribers').value
            if (self.state_pub.get_subscription_count() >= wanted and self.controller_listening()
                    and self.count_subscribers(self.command_topic) >= wanted):   # this node's own, plus a recorder's
                self.started = True
                self.waiting_since = time.monotonic()
                if self.mode == 'lockstep':
                    self.publish_state()
                else:
                    self.timeout_timer.cancel()
                    # the deadline grid starts now; the timer's own grid (creation + m period) with it
                    self.deadline0_ns = time.monotonic_ns()
                    self.stamp0_ns = self.get_clock().now().nanoseconds
                    self.timer = self.create_timer(self.plant.config.dt, self.on_realtime_tick,
                                                   clock=SteadyClock(clock_type=ClockType.STEADY_TIME))
                    self.on_realtime_tick()
                self.get_logger().info(f"controller ready on {self.command_topic}: driving the trip")
                self.warned_publishers = set()
                self.warn_of_other_controllers()
                self.create_timer(1.0, self.warn_of_other_controllers,
                                  clock=SteadyClock(clock_type=ClockType.STEADY_TIME))
            else:
                self.get_logger().info('waiting for a controller on ' + self.command_topic, throttle_duration_sec=5.0)
            return
        if self.mode != 'lockstep':
            return
        timeout = self.get_parameter('command_timeout_s').value
        if time.monotonic() - self.waiting_since > timeout:
            self.timeouts += 1
            self.get_logger().warn(f"no command for step {self.plant.k} within {timeout} s: limp-home",
                                   throttle_duration_sec=5.0)
            self.integrate(None, FAULT_COMMAND_TIMEOUT)
            self.waiting_since = time.monotonic()
            self.publish_state()

    def publisher_names(self, topic):
        """namespace/name of each publisher on ``topic``, one per endpoint (two nodes of one
        name show twice); an endpoint whose node is not discovered yet (_NODE_NAME_UNKNOWN_)
        is left for a later check, which names it."""
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in self.get_publishers_info_by_topic(topic)
                if i.node_name != '_NODE_NAME_UNKNOWN_']

    def warn_of_other_controllers(self):
        """One line (per set of nodes, checked every second of the trip) when more than one
        node publishes commands: another stack, or a node left running, on this ROS domain,
        whose commands would mix with the controller's. Another node publishing states
        (another plant) stops the trip: the run fails (``failure``)."""
        publishers = sorted(set(self.publisher_names(self.command_topic)))
        if len(publishers) > 1 and not set(publishers) <= self.warned_publishers:
            self.warned_publishers |= set(publishers)
            self.get_logger().warn(f"{len(publishers)} nodes publish on {self.command_topic} "
                                   f"({', '.join(publishers)}): "
                                   f"another stack on ROS domain {self.context.get_domain_id()}? their commands mix "
                                   f"with this trip's")
        # a second plant (the same topic, a node left running): counted by endpoint, since two
        # plants of one name show as one node name twice
        plants = self.publisher_names(self.state_topic)
        me = f"{self.get_namespace().rstrip('/')}/{self.get_name()}"
        seen_now = set(plants) - {me} if plants.count(me) <= 1 else set(plants)
        # with those of the last check: a plant that drove in this window and stopped (it saw
        # this one first) has left the graph, but its answers went stale here all the same
        others, self.plants_seen_last = seen_now | self.plants_seen_last, seen_now
        counts = (self.commands_received, self.states_published, self.stale_commands + self.timeouts)
        answers, states, faults = (now - before for now, before in zip(counts, self.counted))
        self.counted = counts
        # another plant drives if it publishes states and, since the last check, more answers
        # came than states went out (the controller answers both) or steps went stale or
        # unanswered; a publisher alone may be one that has just gone (a crashed node stays
        # in the graph until its lease ends)
        if others and (answers > 1.2 * states + 5 or faults) and not self.done:
            # the run cannot be this plant's any more: stop it now rather than drive on
            # (in lockstep the controller, answering both, fell a second behind each step)
            self.other_plants |= others
            self.stopped_at = self.plant.k
            self.done = True
            if not self.finished.done():
                self.finished.set_result(True)

    def controller_listening(self):
        """True once the controller listens: a node that publishes on the command topic also
        subscribes to the states, and this node's state publisher has matched every state
        subscriber the graph shows (so the controller's own too). A passive listener (a bag
        recorder, Foxglove) started first satisfies a count of subscribers, not this. A
        subscriber that never matches (incompatible QoS) holds the start for
        START_MATCH_WAIT_S at most, then the trip starts (and says so)."""
        controllers = {(i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(self.command_topic)}
        subscribers = self.get_subscriptions_info_by_topic(self.state_topic)
        if not any((i.node_namespace, i.node_name) in controllers for i in subscribers):
            self.listening_since = None
            return False
        now = time.monotonic()
        self.listening_since = self.listening_since or now
        matched = self.state_pub.get_subscription_count()
        if matched >= len(subscribers):
            return True
        if now - self.listening_since > START_MATCH_WAIT_S:
            self.get_logger().warn(f"{len(subscribers) - matched} of {len(subscribers)} state subscribers not matched "
                                   f"after {START_MATCH_WAIT_S:g} s (incompatible QoS?): starting without them")
            return True
        return False

    # --- realtime -------------------------------------------------------------------
    def on_realtime_tick(self):
        """Every state due by now: integrate the step whose state went out last with the
        latest command (zero-order hold; the ECMS answers within the 10 ms), then publish
        the next state, stamped with its deadline."""
        now = time.monotonic_ns()
        due = (now - self.deadline0_ns) // self.dt_ns          # the last step whose deadline has come
        timeout = self.get_parameter('command_timeout_s').value
        while not self.done and self.ticks <= due:
            if self.ticks:
                if self.latest is None or time.monotonic() - self.latest_time > timeout:
                    self.timeouts += 1
                    self.integrate(None, FAULT_COMMAND_TIMEOUT)
                else:
                    self.integrate(command_from_msg(self.latest))
            self.published_ns.append(time.monotonic_ns())
            self.ticks += 1
            self.publish_state()


def realtime_summary(published_ns, deadline0_ns, dt_ns):
    """One line on a real-time trip: steps, mean period of the publish times, lateness of
    state k behind its deadline deadline0 + k dt (median, p99, max) and overruns (a whole
    period or more late)."""
    import numpy as np

    if len(published_ns) < 2:
        return f"realtime: {len(published_ns)} steps"
    published = np.asarray(published_ns, np.int64)
    late = (published - (deadline0_ns + np.arange(published.size, dtype=np.int64) * dt_ns)) / 1e6
    period = (published_ns[-1] - published_ns[0]) / (len(published_ns) - 1) / 1e6
    return (f"realtime: {len(published_ns)} steps, mean period {period:.4f} ms (deadlines every {dt_ns / 1e6:g} ms), "
            f"lateness median {np.median(late):.3f} ms, p99 {np.percentile(late, 99):.3f} ms, max {late.max():.3f} ms, "
            f"overruns {int(np.sum(late >= dt_ns / 1e6))}, skipped steps 0")


def main(args=None):
    return run_node('plant_node', __doc__, PARAMETERS, PlantNode, args, finished=lambda node: node.done)


if __name__ == '__main__':
    sys.exit(main())
