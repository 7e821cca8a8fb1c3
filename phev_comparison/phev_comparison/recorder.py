"""recorder: records a run's topics (plan, plant state, commands) into a rosbag2 MCAP bag.

    ros2 run phev_bringup recorder --ros-args -p out:=runs/my_run -p use_sim_time:=true

Raw CDR from rclpy subscriptions goes into a phev_core.bag_writer.BagWriter (rosbag2
directory, ``<name>_0.mcap`` + metadata.yaml, readable by `ros2 bag info`, Foxglove and
the mcap reader). One clock per bag: the log time of a message is the time on this node's
clock when it was received (as `ros2 bag record` does), so with use_sim_time (lockstep)
the plan, the states and the commands share the plant's sim time from 0, and in
realtime the wall clock. Deep, reliable queues (in lockstep nothing waits for the
recorder once the trip runs, so it must not drop); the state topic is subscribed once the
command topic has matched a controller's publisher, so a plant started with
``state_subscribers:=2`` waits until the bag will hold the run from step 0; the plan
topic is transient_local, so a plan published before the recorder started is still
recorded.

The bag closes on SIGINT and SIGTERM (phev_core.node_support.StopSignals: the spin returns
after the callback in progress, so no write is cut half-way) and, with
``stop_on_trip_finished``, after the state that ends the trip and the command answering
the state before it: with separate processes that command can arrive after the final
state, so the bag waits for it (at most ``FINAL_COMMAND_WAIT_S`` on the steady clock,
since sim time stops with the plant). A plant that goes away before its trip-finished
state reached the bag (it crashed, was stopped, or exited while this process was held
up) does not leave the recorder waiting: once states were recorded, or a node published them,
and no node publishes them any more, the bag closes with a warning. After SIGKILL the bag's complete chunks (64 KiB,
flushed as they fill) are recovered by `report`.
"""

import sys

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

from phev_core.bag_writer import BagWriter
from phev_core.errors import InputError
from phev_core.node_support import ArrivalGaps, declare_parameters, run_node
from phev_core.topics import COMMAND, RUN_TOPICS, STATE, TIME_BASE_KEY, TIME_BASE_SIM, TIME_BASE_WALL

PARAMETERS = (
    ('out', '', 'bag directory to create (must not exist yet)', None, True),
    ('stop_on_trip_finished', True, 'close the bag and exit after the state with trip_finished', None, True),
)
QUEUE_DEPTH = 1000
# on sim time (lockstep, as fast as the stack runs): a recorder behind by seconds still drops nothing
LOCKSTEP_QUEUE_DEPTH = 20000
FINAL_COMMAND_WAIT_S = 1.0
# how often the recorder checks that the states' publisher (the plant) is still there
PUBLISHER_CHECK_S = 0.5


def trip_finished_offset(raw, cache):
    """Where PlantState.trip_finished (its last field, a bool) sits in a CDR message: every
    field after the header's frame_id string has a fixed size, so the offset depends on
    that string's length only (the writer may pad the end, so it is not the last byte).
    Found once per length from a serialized template in which it is the last non-zero byte."""
    length = int.from_bytes(raw[12:16], 'little')       # after encapsulation (4) and stamp (8)
    if length not in cache:
        from rclpy.serialization import serialize_message

        from phev_msgs.msg import PlantState

        template = PlantState(trip_finished=True)
        template.header.frame_id = 'x' * max(length - 1, 0)
        data = serialize_message(template)
        cache[length] = max(i for i, byte in enumerate(data) if byte and i >= 16)
    return cache[length]


class RecorderNode(Node):
    def __init__(self, custom_data=None, recorded=RUN_TOPICS, **kwargs):
        super().__init__('recorder', **kwargs)
        declare_parameters(self, PARAMETERS)
        out = self.get_parameter('out').value
        if not out:
            raise InputError('parameter', 'out', '', 'give the bag directory to create')
        self.stop_on_finish = self.get_parameter('stop_on_trip_finished').value
        names = {topic: self.resolve_topic_name(topic.name) for topic in recorded}
        sim_time = bool(self.get_parameter('use_sim_time').value)
        custom_data = {**(custom_data or {}), TIME_BASE_KEY: TIME_BASE_SIM if sim_time else TIME_BASE_WALL}
        try:
            self.bag = BagWriter(out, {names[topic]: (topic.type, topic.bag_qos()) for topic in recorded},
                                 custom_data, library='phev_comparison recorder')
        except FileExistsError:
            raise InputError(out, 'out', out, 'exists already: the recorder never overwrites a bag') from None
        except OSError as error:
            raise InputError(out, 'out', out, f"cannot create the bag: {error.strerror or error}") from None
        self.finished = Future()
        self.clock = self.get_clock()
        self.final_step = None          # step of the trip-finished state, once seen
        self.last_command = None        # raw CDR of the latest command, parsed only at the end
        self.waiting_since = None
        self.state_gaps = ArrivalGaps()   # the states' arrivals: the longest wait, and whether any came
        self.plant_seen = False           # a publisher of the states was matched once
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        waits_for_command = COMMAND in recorded
        self.subscriptions_by_topic = {}
        queue = LOCKSTEP_QUEUE_DEPTH if self.get_parameter('use_sim_time').value else QUEUE_DEPTH
        subscribe = lambda topic, callback: self.subscriptions_by_topic.setdefault(topic, self.create_subscription(
            topic.msg_class(), names[topic], callback, topic.qos_profile(depth=max(topic.depth, queue)), raw=True))
        for topic in recorded:
            if topic is COMMAND:
                subscribe(topic, self._command_callback(names[topic]))
            elif topic is not STATE:
                subscribe(topic, self._callback(names[topic]))
        state_callback = self._state_callback(names[STATE], waits_for_command) if STATE in recorded else None
        if state_callback is not None and waits_for_command:
            # The state subscription comes once the command subscription has matched a
            # controller: a plant waiting for two state subscribers (state_subscribers = 2)
            # then starts only when this bag will have the commands from step 0 as well.
            def subscribe_state_when_matched():
                if self.subscriptions_by_topic[COMMAND].get_publisher_count():
                    self.match_timer.cancel()
                    subscribe(STATE, state_callback)
            self.match_timer = self.create_timer(0.01, subscribe_state_when_matched, clock=self.steady)
        elif state_callback is not None:
            subscribe(STATE, state_callback)
        if state_callback is not None and self.stop_on_finish:
            self.publisher_timer = self.create_timer(PUBLISHER_CHECK_S, self._finish_if_plant_gone, clock=self.steady)
        self.get_logger().info(f"recording {', '.join(names.values())} into {out}")

    def _callback(self, name):
        return lambda raw: self.bag.write(name, raw, self.clock.now().nanoseconds)

    def _command_callback(self, name):
        def on_command(raw):
            self.bag.write(name, raw, self.clock.now().nanoseconds)
            self.last_command = raw
            if self.final_step is not None:
                self._finish_if_answered()
        return on_command

    def _state_callback(self, name, waits_for_command):
        finished_at = {}

        def on_state(raw):
            self.state_gaps.arrived()
            self.bag.write(name, raw, self.clock.now().nanoseconds)
            if self.stop_on_finish and raw[trip_finished_offset(raw, finished_at)] and self.final_step is None:
                if not waits_for_command:
                    self.finished.set_result(True)
                    return
                from rclpy.serialization import deserialize_message

                from phev_msgs.msg import PlantState

                self.final_step = deserialize_message(raw, PlantState).step
                self.waiting_since = self.steady.now()
                self.create_timer(0.05, self._finish_if_answered, clock=self.steady)
                self._finish_if_answered()
        return on_state

    def _finish_if_plant_gone(self):
        subscription = self.subscriptions_by_topic.get(STATE)
        if subscription is None or self.finished.done() or self.final_step is not None:
            return
        if subscription.get_publisher_count():
            self.plant_seen = True
            return
        if self.state_gaps.count:
            self.get_logger().warning(f"no node publishes {subscription.topic_name} any more and the trip-finished "
                                      f"state never came: closing the bag (the run is incomplete)")
        elif self.plant_seen:
            # subscribed as the trip started, it missed all of a short lockstep trip
            self.get_logger().warning(f"the node that published {subscription.topic_name} went away before any of "
                                      f"its states reached this recorder: closing the bag (it holds no run)")
        else:
            return                       # no plant yet: wait for one
        self.finished.set_result(True)

    def _finish_if_answered(self):
        """Finish once the command for the step before the final state is in the bag (or
        FINAL_COMMAND_WAIT_S after that state: a stack whose controller stopped answering
        still gets its bag closed)."""
        if self.finished.done():
            return
        answered = False
        if self.last_command is not None:
            from rclpy.serialization import deserialize_message

            from phev_msgs.msg import PowertrainCommand

            answered = deserialize_message(self.last_command, PowertrainCommand).step + 1 >= self.final_step
        waited = (self.steady.now() - self.waiting_since).nanoseconds * 1e-9
        if answered or waited >= FINAL_COMMAND_WAIT_S:
            if not answered:
                self.get_logger().warning(f"no command for step {self.final_step - 1} within "
                                          f"{FINAL_COMMAND_WAIT_S} s of the final state: closing without it")
            self.finished.set_result(True)

    def close(self):
        if not self.bag.closed:
            self.bag.close()
            self.get_logger().info(f"closed {self.bag.path}: {sum(self.bag.counts.values())} messages; the longest "
                                   f"wait between two states was {self.state_gaps.longest_s * 1e3:.1f} ms")


def main(args=None):
    return run_node('recorder', __doc__, PARAMETERS, RecorderNode, args, finished=lambda node: node.finished.done())


if __name__ == '__main__':
    sys.exit(main())
