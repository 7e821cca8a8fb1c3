"""Message type support for reading and writing rosbag2 MCAP bags without a ROS graph.

rosbags ships the standard ROS 2 Jazzy types; the project's own phev_msgs types are
registered from the .msg/.srv files installed with phev_msgs (found through the ament
index, as ROS 2 itself finds them), so the definitions and RIHS01 hashes written to a
bag are those of the interfaces that were built.
"""

from functools import lru_cache
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PHEV_MSGS = 'phev_msgs'
_NO_TIME = QosTime(sec=0, nsec=0)


def qos(reliable=True, transient_local=False, depth=10):
    """A QoS profile as recorded in rosbag2 metadata (offered_qos_profiles)."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=_NO_TIME,
        lifespan=_NO_TIME,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_NO_TIME,
        avoid_ros_namespace_conventions=False,
    )


def phev_msgs_definitions(share_dir=None):
    """Type name -> message definition text for every phev_msgs message and service part.

    Services become their request and response types (``phev_msgs/srv/X_Request``...),
    the form in which rosbag2 and rclpy know them.
    """
    if share_dir is None:
        try:
            share_dir = get_package_share_directory(PHEV_MSGS)
        except PackageNotFoundError:
            raise RuntimeError(
                "phev_msgs is not installed in AMENT_PREFIX_PATH: build the workspace "
                "(make build) and source install/setup.bash") from None
    share = Path(share_dir)
    definitions = {}
    for path in sorted((share / 'msg').glob('*.msg')):
        definitions[f'{PHEV_MSGS}/msg/{path.stem}'] = path.read_text()
    for path in sorted((share / 'srv').glob('*.srv')):
        request, response = path.read_text().split('\n---\n')
        definitions[f'{PHEV_MSGS}/srv/{path.stem}_Request'] = request
        definitions[f'{PHEV_MSGS}/srv/{path.stem}_Response'] = response
    return definitions


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Jazzy typestore with phev_msgs registered (when it is installed)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        definitions = phev_msgs_definitions()
    except RuntimeError:
        return store
    types = {}
    for name, text in definitions.items():
        # rosbags' .msg parser files every type under <pkg>/.../msg/; service parts keep
        # the name rclpy and rosbag2 give them (phev_msgs/srv/ComputePlan_Request).
        (parsed,) = get_types_from_msg(text, name).values()
        types[name] = parsed
    store.register(types)
    return store
