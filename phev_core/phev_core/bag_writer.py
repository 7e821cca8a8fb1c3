"""rosbag2 MCAP bags as ROS 2 Jazzy's rosbag2 writes them, for every bag the project
writes (trip bags, plan bags, run bags).

A bag is a directory ``<name>/`` with ``<name>_0.mcap`` (what rosbag2 names the first
file; ``ros2 bag reindex`` looks for ``.+_(\\d+)\\.mcap``) and ``metadata.yaml``
(version 9, ros_distro jazzy). In the MCAP file: the profile 'ros2', one ros2msg schema
per type with the full definition, channels whose metadata carry
``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01) as rosbag2_storage_mcap writes
them, and at close the 'rosbag2' metadata record holding the serialized bag metadata,
so a bare .mcap keeps the custom data.

Durability: small chunks (``chunk_bytes``, 64 KiB by default) are written and flushed
as they fill, and metadata.yaml is written at open and rewritten at close, so a closed
bag is complete and a killed writer leaves a file whose complete chunks can be
recovered (phev_core.bag_reader).
"""

import struct
from pathlib import Path

import yaml

CHUNK_BYTES = 64 * 1024
ROS_DISTRO = 'jazzy'


def header_stamp_ns(raw):
    """The std_msgs/Header stamp at the start of a CDR message (after the 4-byte encapsulation)."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


def mcap_file_name(bag_dir):
    return f'{Path(bag_dir).name}_0.mcap'


class BagWriter:
    """Writes serialized (CDR) messages of known types into a rosbag2 MCAP directory."""

    def __init__(self, path, topics, custom_data=None, chunk_bytes=CHUNK_BYTES, library='phev_core bag_writer'):
        """``topics``: topic name -> (type name, QoS as phev_core.bag_types.qos). ``path``
        must not exist yet (callers decide what may be replaced)."""
        from mcap.writer import CompressionType, Writer
        from rosbags.rosbag2.metadata import dump_qos_v9

        from phev_core.bag_types import typestore

        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=False)
        self.file_name = mcap_file_name(self.path)
        self.stream = open(self.path / self.file_name, 'wb')
        self.chunk_bytes = chunk_bytes
        self.writer = Writer(self.stream, chunk_size=chunk_bytes, compression=CompressionType.NONE)
        self.writer.start(profile='ros2', library=library)
        store = typestore()
        self.topics = {}
        self.counts = {}
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for topic, (msgtype, qos) in topics.items():
            definition, _ = store.generate_msgdef(msgtype, ros_version=2)
            schema = self.writer.register_schema(msgtype, 'ros2msg', definition.encode())
            rihs = store.hash_rihs01(msgtype)
            qos_text = yaml.safe_dump(dump_qos_v9([qos]), default_flow_style=False)
            channel = self.writer.register_channel(topic, 'cdr', schema,
                                                   {'offered_qos_profiles': qos_text, 'topic_type_hash': rihs})
            self.topics[topic] = (channel, msgtype, qos, rihs)
            self.counts[topic] = 0
        self.first, self.last = None, None
        self.closed = False
        self._chunks_seen = 0
        self.write_metadata()

    def write(self, topic, raw, log_time_ns=None):
        """Add one message; ``log_time_ns`` None: the message's header stamp."""
        if self.closed:
            return
        channel = self.topics[topic][0]
        stamp = header_stamp_ns(raw) if log_time_ns is None else int(log_time_ns)
        self.writer.add_message(channel, log_time=stamp, data=bytes(raw), publish_time=stamp,
                                sequence=self.counts[topic])
        self.counts[topic] += 1
        self.first = stamp if self.first is None else min(self.first, stamp)
        self.last = stamp if self.last is None else max(self.last, stamp)
        position = self.stream.tell()
        if position // self.chunk_bytes != self._chunks_seen:   # a chunk went to the file: push it out
            self._chunks_seen = position // self.chunk_bytes
            self.stream.flush()

    def metadata(self):
        """The rosbag2 bag metadata (what metadata.yaml holds under rosbag2_bagfile_information)."""
        from rosbags.rosbag2.metadata import dump_qos_v9

        start = self.first or 0
        duration = (self.last - self.first) if self.first is not None else 0
        count = sum(self.counts.values())
        return {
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
            'custom_data': self.custom_data or None, 'ros_distro': ROS_DISTRO,
        }

    def write_metadata(self):
        text = yaml.safe_dump({'rosbag2_bagfile_information': self.metadata()}, default_flow_style=False)
        temporary = self.path / 'metadata.yaml.tmp'
        temporary.write_text(text)
        temporary.replace(self.path / 'metadata.yaml')

    def close(self):
        """Finish the MCAP file (summary, the 'rosbag2' metadata record) and metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        serialized = yaml.safe_dump({'rosbag2_bagfile_information': self.metadata()}, default_flow_style=False)
        self.writer.add_metadata('rosbag2', {'serialized_metadata': serialized, 'ROS_DISTRO': ROS_DISTRO})
        self.writer.finish()
        self.stream.close()
        self.write_metadata()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
