"""Recorder: raw CDR from rclpy subscriptions into one rosbag2 MCAP directory per run.

The bag is a rosbag2 directory (metadata.yaml + .mcap, storage 'mcap', version 9) with
the message definitions (ros2msg schemas) and QoS of every topic, readable by
`ros2 bag info`, Foxglove and the `mcap` reader. It flushes as it goes: small MCAP
chunks (64 KiB, a few hundred 100 Hz messages) are written and flushed to the file as
they fill, and metadata.yaml is written when the bag opens and rewritten at close, so
after Ctrl-C (SIGINT/SIGTERM close the bag) or when another node dies, the bag is
closed and readable up to the last message. Log times are the messages' header stamps
(sim time in lockstep), so a replay runs at the simulated pace.
"""

import struct
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.rosbag2.metadata import dump_qos_v9

from phev_core.bag_types import typestore
from phev_core.topics import RUN_TOPICS

CHUNK_BYTES = 64 * 1024


def header_stamp_ns(raw):
    """The std_msgs/Header stamp at the start of a CDR message (after the 4-byte encapsulation)."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


class BagRecorder:
    """Writes serialized messages of known types to a rosbag2 MCAP directory."""

    def __init__(self, path, topics, custom_data=None):
        """``topics``: topic -> (type name, QoS for the metadata, as phev_core.bag_types.qos)."""
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=False)
        self.file_name = f'{self.path.name}.mcap'
        self.stream = open(self.path / self.file_name, 'wb')
        self.writer = Writer(self.stream, chunk_size=CHUNK_BYTES, compression=CompressionType.NONE)
        self.writer.start(profile='ros2', library='phev_bringup recorder')
        store = typestore()
        self.topics = {}
        self.counts = {}
        self.custom_data = dict(custom_data or {})
        for topic, (msgtype, qos) in topics.items():
            definition, _ = store.generate_msgdef(msgtype, ros_version=2)
            schema = self.writer.register_schema(msgtype, 'ros2msg', definition.encode())
            qos_text = yaml.safe_dump(dump_qos_v9([qos]), default_flow_style=False)
            channel = self.writer.register_channel(topic, 'cdr', schema, {'offered_qos_profiles': qos_text})
            self.topics[topic] = (channel, msgtype, qos, store.hash_rihs01(msgtype))
            self.counts[topic] = 0
        self.first, self.last = None, None
        self.closed = False
        self._chunks_seen = 0
        self.write_metadata()

    def write(self, topic, raw, log_time_ns=None):
        if self.closed:
            return
        channel = self.topics[topic][0]
        stamp = header_stamp_ns(raw) if log_time_ns is None else log_time_ns
        self.writer.add_message(channel, log_time=stamp, data=bytes(raw), publish_time=stamp,
                                sequence=self.counts[topic])
        self.counts[topic] += 1
        self.first = stamp if self.first is None else min(self.first, stamp)
        self.last = stamp if self.last is None else max(self.last, stamp)
        position = self.stream.tell()
        if position // CHUNK_BYTES != self._chunks_seen:   # a chunk went to the file: push it out
            self._chunks_seen = position // CHUNK_BYTES
            self.stream.flush()

    def write_metadata(self):
        start = self.first or 0
        duration = (self.last - self.first) if self.first is not None else 0
        count = sum(self.counts.values())
        info = {
            'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': [self.file_name],
            'duration': {'nanoseconds': duration}, 'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': msgtype, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': dump_qos_v9([qos]), 'type_description_hash': rihs},
                 'message_count': self.counts[topic]}
                for topic, (_, msgtype, qos, rihs) in self.topics.items()],
            'compression_format': '', 'compression_mode': '',
            'files': [{'path': self.file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': self.custom_data or None, 'ros_distro': 'jazzy',
        }
        temporary = self.path / 'metadata.yaml.tmp'
        temporary.write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False))
        temporary.replace(self.path / 'metadata.yaml')

    def close(self):
        if self.closed:
            return
        self.closed = True
        self.writer.finish()
        self.stream.close()
        self.write_metadata()


def make_recorder_node(context, path, custom_data=None, recorded=RUN_TOPICS):
    """A node that records the ``recorded`` topics (phev_core.topics.Topic) raw into a
    BagRecorder at ``path``, under their resolved names (namespace and remapping applied)."""
    from rclpy.node import Node

    node = Node('recorder', context=context)
    names = {topic: node.resolve_topic_name(topic.name) for topic in recorded}
    recorder = BagRecorder(path, {names[topic]: (topic.type, topic.bag_qos()) for topic in recorded}, custom_data)
    for topic in recorded:
        # a deep queue: in lockstep nothing waits for the recorder, so it must not drop
        node.create_subscription(topic.msg_class(), names[topic], lambda raw, t=names[topic]: recorder.write(t, raw),
                                 topic.qos_profile(depth=max(topic.depth, 1000)), raw=True)
    node.bag = recorder
    return node
