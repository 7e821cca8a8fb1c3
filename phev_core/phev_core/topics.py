"""The topic table: every topic and service between the nodes, with its type and QoS.

One place for the names the nodes, the recorder, the report and the runner use (design
brief, "Topics, QoS and modes"). Names are relative, as in ros2/demos, so that a user can
start the stack in a namespace or remap a topic; /clock is absolute by ROS convention.
Recorded bags carry the resolved (absolute) names; ``Topic.matches`` accepts them in any
namespace.

No rclpy at import: ``Topic.qos_profile()`` and ``Topic.msg_class()`` import lazily, so
the plain-Python parts of the project (report, bag tools) can read this table.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Topic:
    name: str                 # relative (or absolute for /clock)
    type: str                 # rosbag2 / rosidl type name, e.g. phev_msgs/msg/PlantState
    depth: int
    transient_local: bool = False

    @property
    def absolute(self):
        """The name as resolved in the root namespace (what a bag records)."""
        return self.name if self.name.startswith('/') else '/' + self.name

    def matches(self, recorded_name):
        """True for this topic's recorded name in the root or any namespace."""
        return recorded_name == self.absolute or recorded_name.endswith('/' + self.name.lstrip('/'))

    def qos_profile(self, depth=None):
        """The rclpy QoSProfile (reliable; transient_local where a late joiner needs the last message)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(depth=self.depth if depth is None else depth, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local
                          else DurabilityPolicy.VOLATILE)

    def bag_qos(self):
        """The QoS as rosbag2 metadata records it (offered_qos_profiles)."""
        from phev_core.bag_types import qos

        return qos(transient_local=self.transient_local, depth=self.depth)

    def msg_class(self):
        """The rclpy message class of this topic."""
        import importlib

        package, kind, name = self.type.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)


PLAN = Topic('phev/plan', 'phev_msgs/msg/DischargePlan', depth=1, transient_local=True)
STATE = Topic('phev/plant/state', 'phev_msgs/msg/PlantState', depth=10)
COMMAND = Topic('phev/ecms/command', 'phev_msgs/msg/PowertrainCommand', depth=10)
# The trip the plant replays, latched before its first state (a controller checks its plan's route against it).
TRIP = Topic('phev/plant/trip', 'phev_msgs/msg/TripInfo', depth=1, transient_local=True)
# The hindsight bound's SoC trajectory (every 10 s of the trip as driven, log time = sim
# time), in the bag beside the bound's JSON (bounds/<trip>/), to open with a run bag.
HINDSIGHT_SOC = Topic('phev/hindsight/soc', 'std_msgs/msg/Float64', depth=1)
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', depth=10)
COMPUTE_PLAN_SERVICE = 'phev/planner/compute_plan'

# History kept by the publishers of the 100 Hz topics (state, command) in lockstep. A
# reliable writer can resend a sample only while it is in its history: with depth 10, a
# reader (the recorder in its own process) that missed packets for a few ms of a fast
# lockstep run lost hundreds of states for good. 5000 samples (~1.5 MB) cover seconds of
# lockstep. In real time the stream runs at 100 Hz and 10 is what the real-time budgets
# were met with; the deep history there made the separate-process real-time test miss
# its 10 ms grid by up to 320 ms in 3 of 8 runs, so it is for lockstep only.
LOCKSTEP_WRITER_HISTORY = 5000


def stream_depth(topic, lockstep):
    """The history of a publisher of the 100 Hz ``topic``: deep in lockstep, the topic's own otherwise."""
    return LOCKSTEP_WRITER_HISTORY if lockstep else topic.depth


# What a run bag holds (recorder) and what the report reads.
RUN_TOPICS = (PLAN, STATE, COMMAND)


# What the log times and stamps of a bag count from (its custom_data phev.time_base), so that
# bags of one run opened side by side (Foxglove) can be told apart: run bags of lockstep
# runs, either engine, are on sim time (ns from the trip's start, the plan at 0); a recorder
# on the wall clock (realtime) and plan bags (stamped when planned) are on UTC ns since the
# epoch. Trip bags keep the log's own time (bags/README.md).
TIME_BASE_KEY = 'phev.time_base'
TIME_BASE_SIM = 'sim time: ns from the start of the trip'
TIME_BASE_WALL = 'wall clock: UTC ns since the epoch'
