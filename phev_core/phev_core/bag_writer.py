"""rosbag2 MCAP bags as ROS 2 Jazzy's rosbag2 writes them, for every bag the project
writes (trip bags, plan bags, run bags).

A bag is a directory ``<name>/`` with ``<name>_0.mcap`` (what rosbag2 names the first
file; ``ros2 bag reindex`` looks for ``.+_(\\d+)\\.mcap``) and ``metadata.yaml``
(version 9, ros_distro jazzy). In the MCAP file: the profile 'ros2', one ros2msg schema
per type with the full definition, channels whose metadata carry
``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01) as rosbag2_storage_mcap writes
them, and at close the 'rosbag2' metadata record holding the serialized bag metadata,
so a bare .mcap keeps the custom data.

Two writers:
- ``BagWriter``: messages one at a time (the recorder, trip, plan and bound bags), through
  mcap's own ``mcap.writer.Writer``, uncompressed.
- ``RowsBagWriter``: whole arrays of fixed-size messages (the library engine's run bags,
  100 Hz states and commands built by numpy, phev_core.cdr_layout), each block of rows an
  uncompressed chunk laid out by numpy straight from its buffer, 10-20x faster than one
  Python call per message; the records around them (header, schemas, channels, indexes,
  summary) are mcap's own (mcap.records).

Durability: both write and flush small chunks (``chunk_bytes``, 64 KiB by default) as they
fill, and metadata.yaml is written at open and rewritten at close, so a closed bag is
complete and a killed writer leaves a file whose complete chunks can be recovered
(phev_core.bag_reader).
"""

import struct
import zlib
from pathlib import Path

import numpy as np
import yaml

CHUNK_BYTES = 64 * 1024
ROS_DISTRO = 'jazzy'
MCAP_MAGIC = b'\x89MCAP0\r\n'
MESSAGE_OPCODE = 0x05
MESSAGE_FIXED = 2 + 4 + 8 + 8           # channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')


def header_stamp_ns(raw):
    """The std_msgs/Header stamp at the start of a CDR message (after the 4-byte encapsulation)."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


def mcap_file_name(bag_dir):
    return f'{Path(bag_dir).name}_0.mcap'


def _message_records_dtype(sizes):
    """One row of message records, one per payload size, packed back to back."""
    fields = []
    for i, size in enumerate(sizes):
        fields += [(f'op{i}', 'u1'), (f'len{i}', '<u8'), (f'ch{i}', '<u2'), (f'seq{i}', '<u4'), (f'log{i}', '<u8'),
                   (f'pub{i}', '<u8'), (f'data{i}', 'u1', (size,))]
    return np.dtype(fields)


def _yaml_text(data):
    """YAML as rosbag2 writes it; libyaml's emitter where PyYAML has it (the same text, 5x faster:
    a bag's metadata is rewritten on every flush)."""
    return yaml.dump(data, Dumper=getattr(yaml, 'CSafeDumper', yaml.SafeDumper), default_flow_style=False)


class _RosbagDirectory:
    """What both writers share: the bag's folder, its topics (schema text, QoS, type hash)
    and message counts, and metadata.yaml."""

    def __init__(self, path, topics, custom_data=None, bag_name=None):
        from rosbags.rosbag2.metadata import dump_qos_v9

        from phev_core.bag_types import typestore

        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=False)
        self.file_name = mcap_file_name(bag_name or self.path)
        store = typestore()
        self.topics = {}                          # topic -> (channel id, type, QoS, RIHS01 hash)
        self.definitions = {}                     # topic -> its type's full ros2msg definition
        self.counts = {}
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for topic, (msgtype, qos) in topics.items():
            self.definitions[topic] = store.generate_msgdef(msgtype, ros_version=2)[0]
            self.topics[topic] = (len(self.topics) + 1, msgtype, qos, store.hash_rihs01(msgtype))
            self.counts[topic] = 0
        self.qos_texts = {topic: _yaml_text(dump_qos_v9([qos])) for topic, (_, _, qos, _) in self.topics.items()}
        self.first, self.last = None, None
        self.closed = False

    def channel_metadata(self, topic):
        return {'offered_qos_profiles': self.qos_texts[topic], 'topic_type_hash': self.topics[topic][3]}

    def _count(self, topic, n, first, last):
        self.counts[topic] += n
        self.first = first if self.first is None else min(self.first, first)
        self.last = last if self.last is None else max(self.last, last)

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

    def rosbag2_metadata_record(self):
        """The 'rosbag2' MCAP metadata record's content, as rosbag2_storage_mcap writes it at close."""
        return {'serialized_metadata': _yaml_text({'rosbag2_bagfile_information': self.metadata()}),
                'ROS_DISTRO': ROS_DISTRO}

    def write_metadata(self):
        text = _yaml_text({'rosbag2_bagfile_information': self.metadata()})
        temporary = self.path / 'metadata.yaml.tmp'
        temporary.write_text(text)
        temporary.replace(self.path / 'metadata.yaml')

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class BagWriter(_RosbagDirectory):
    """Writes serialized (CDR) messages of known types, one at a time, into a rosbag2 MCAP
    directory through mcap's Writer."""

    def __init__(self, path, topics, custom_data=None, chunk_bytes=CHUNK_BYTES, library='phev_core bag_writer',
                 bag_name=None):
        """``topics``: topic name -> (type name, QoS as phev_core.bag_types.qos). ``path``
        must not exist yet (callers decide what may be replaced). ``bag_name``: the name the
        MCAP file is named after, where the bag is written under a temporary folder name and
        renamed once closed (default: the folder's)."""
        from mcap.writer import CompressionType, Writer

        super().__init__(path, topics, custom_data, bag_name)
        self.stream = open(self.path / self.file_name, 'wb')
        self.writer = Writer(self.stream, chunk_size=chunk_bytes, compression=CompressionType.NONE)
        self.writer.start(profile='ros2', library=library)
        for topic, (channel, msgtype, _, _) in self.topics.items():
            schema = self.writer.register_schema(msgtype, 'ros2msg', self.definitions[topic].encode())
            registered = self.writer.register_channel(topic, 'cdr', schema, self.channel_metadata(topic))
            assert registered == channel, (registered, channel)
        self.stream.flush()
        self.write_metadata()

    def write(self, topic, raw, log_time_ns=None):
        """Add one message; ``log_time_ns`` None: the message's header stamp."""
        if self.closed:
            return
        stamp = header_stamp_ns(raw) if log_time_ns is None else int(log_time_ns)
        self.writer.add_message(self.topics[topic][0], stamp, raw, stamp, self.counts[topic] & 0xFFFFFFFF)
        self._count(topic, 1, stamp, stamp)
        self.stream.flush()                       # a chunk mcap's writer finished reaches the file now

    def close(self):
        """Finish the MCAP file (the 'rosbag2' metadata record, the last chunk, the summary
        and footer) and metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self.writer.add_metadata('rosbag2', self.rosbag2_metadata_record())
        self.writer.finish()
        self.stream.close()
        self.write_metadata()


class RowsBagWriter(_RosbagDirectory):
    """Writes arrays of fixed-size serialized (CDR) messages into a rosbag2 MCAP directory,
    a block of rows per chunk laid out by numpy (and the odd single message as a block of one)."""

    def __init__(self, path, topics, custom_data=None, chunk_bytes=CHUNK_BYTES, library='phev_core bag_writer',
                 bag_name=None):
        """As BagWriter's."""
        from mcap.data_stream import RecordBuilder
        from mcap.records import Channel, Header, Schema

        super().__init__(path, topics, custom_data, bag_name)
        self.stream = open(self.path / self.file_name, 'wb')
        self.chunk_bytes = chunk_bytes
        self._records = RecordBuilder()
        self._chunk_indexes = []
        self._channel_counts = {}                 # channel id -> messages, in the order of their first
        self.chunk_count = 0
        self.stream.write(MCAP_MAGIC)
        Header(profile='ros2', library=library).write(self._records)
        self._schemas, self._channels = [], []
        for topic, (channel_id, msgtype, _, _) in self.topics.items():
            self._schemas.append(Schema(id=channel_id, name=msgtype, encoding='ros2msg',
                                        data=self.definitions[topic].encode()))
            self._channels.append(Channel(id=channel_id, topic=topic, message_encoding='cdr', schema_id=channel_id,
                                          metadata=self.channel_metadata(topic)))
        # top-level records before the first chunk (and repeated in the summary)
        self._opening = b''.join(self._record_bytes(record) for record in self._schemas + self._channels)
        self.stream.write(self._records.end())
        self.stream.flush()
        self.write_metadata()

    def write(self, topic, raw, log_time_ns=None):
        """Add one message (a chunk of its own); ``log_time_ns`` None: the message's header stamp."""
        stamp = header_stamp_ns(raw) if log_time_ns is None else int(log_time_ns)
        self.write_rows([(topic, np.frombuffer(raw, np.uint8).reshape(1, -1), np.array([stamp], np.int64))])

    def write_rows(self, columns):
        """Add ``n`` rows of fixed-size messages, each row one message per column in column
        order (e.g. the state of step k, then the command answering it). ``columns``:
        [(topic, payloads, log times ns as int array (n,))], payloads a uint8 array (n, size)
        or phev_core.cdr_layout.EncodedRows (encoded block by block straight into the chunk
        buffer), every column the same n and its log times non-decreasing. Each block of
        rows is a chunk of its own, written from the numpy buffer without further copies."""
        if self.closed or not columns:
            return
        if self._opening:                         # the schemas and channels, before the first chunk
            self.stream.write(self._opening)
            self._opening = b''
        rows = len(columns[0][1])
        # a numpy array of CDR rows, or EncodedRows (an ndarray has a .fill too: its type decides)
        encoded = [not isinstance(payloads, np.ndarray) for _, payloads, _ in columns]
        sizes = [payloads.size if lazy else payloads.shape[1] for lazy, (_, payloads, _) in zip(encoded, columns)]
        dtype = _message_records_dtype(sizes)
        offsets = [dtype.fields[f'op{i}'][1] for i in range(len(columns))]
        per_chunk = max(1, self.chunk_bytes // dtype.itemsize)
        block = np.empty(min(rows, per_chunk), dtype)
        for i, size in enumerate(sizes):
            block[f'op{i}'] = MESSAGE_OPCODE
            block[f'len{i}'] = MESSAGE_FIXED + size
        for begin in range(0, rows, per_chunk):
            end = min(rows, begin + per_chunk)
            part = block[:end - begin]
            indexes, first, last = {}, None, None
            for i, (topic, payloads, log_times) in enumerate(columns):
                channel = self.topics[topic][0]
                times = np.asarray(log_times[begin:end], np.int64)
                part[f'ch{i}'] = channel
                part[f'seq{i}'] = (self.counts[topic] + np.arange(end - begin)) & 0xFFFFFFFF
                part[f'log{i}'] = times
                part[f'pub{i}'] = times
                if encoded[i]:
                    payloads.fill(part[f'data{i}'], begin, end)
                else:
                    part[f'data{i}'] = payloads[begin:end]
                index = np.empty((end - begin, 2), '<u8')
                index[:, 0] = times
                index[:, 1] = offsets[i] + np.arange(end - begin, dtype=np.uint64) * dtype.itemsize
                indexes[channel] = index
                self._count(topic, end - begin, int(times[0]), int(times[-1]))
                first = int(times[0]) if first is None else min(first, int(times[0]))
                last = int(times[-1]) if last is None else max(last, int(times[-1]))
            self._write_chunk(memoryview(part).cast('B'), indexes, (first, last))

    @staticmethod
    def _record_bytes(record):
        from mcap.data_stream import RecordBuilder

        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def _count(self, topic, n, first, last):
        super()._count(topic, n, first, last)
        channel = self.topics[topic][0]
        self._channel_counts[channel] = self._channel_counts.get(channel, 0) + n

    def _write_chunk(self, data, indexes, times):
        """An uncompressed chunk of message records, then its message index per channel,
        flushed (a killed writer loses at most the chunk being filled)."""
        from mcap.records import ChunkIndex

        start, end = times
        chunk_offset = self.stream.tell()
        size = len(data)
        head = struct.pack('<BQQQQIIQ', 0x06, 8 + 8 + 8 + 4 + 4 + 8 + size, start, end, size, zlib.crc32(data), 0, size)
        self.stream.write(head)
        self.stream.write(data)
        index_offset = self.stream.tell()
        offsets, pieces, at = {}, [], index_offset
        for channel, table in indexes.items():
            body = table.tobytes()
            offsets[channel] = at
            pieces.append(struct.pack('<BQHI', 0x07, 2 + 4 + len(body), channel, len(body)))
            pieces.append(body)
            at += 15 + len(body)
        index_bytes = b''.join(pieces)
        self.stream.write(index_bytes)
        self.stream.flush()
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=len(head) + size, message_index_offsets=offsets, message_index_length=len(index_bytes),
            compression='', compressed_size=size, uncompressed_size=size))
        self.chunk_count += 1

    def close(self):
        """Finish the MCAP file (the last chunk, the 'rosbag2' metadata record, the summary
        and footer) and metadata.yaml."""
        from mcap.records import DataEnd, Footer, Metadata, MetadataIndex, Statistics, SummaryOffset

        if self.closed:
            return
        self.closed = True
        if self._opening:
            self.stream.write(self._opening)
        metadata_offset = self.stream.tell()
        Metadata(name='rosbag2', metadata=self.rosbag2_metadata_record()).write(self._records)
        metadata_indexes = [MetadataIndex(offset=metadata_offset, length=self._records.count, name='rosbag2')]
        self.stream.write(self._records.end())
        DataEnd(data_section_crc=0).write(self._records)
        self.stream.write(self._records.end())
        summary_start = self.stream.tell()
        statistics = Statistics(
            message_count=sum(self._channel_counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=1, chunk_count=self.chunk_count,
            message_start_time=self.first or 0, message_end_time=self.last or 0,
            channel_message_counts=dict(self._channel_counts))
        groups = [(0x03, self._schemas), (0x04, self._channels), (0x0B, [statistics]),
                  (0x08, self._chunk_indexes), (0x0A, []), (0x0D, metadata_indexes)]
        offsets = []
        for opcode, records in groups:
            begin = self._records.count
            for record in records:
                record.write(self._records)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=self._records.count - begin))
        summary_offset_start = summary_start + self._records.count
        for offset in offsets:
            offset.write(self._records)
        summary = self._records.end()
        crc = zlib.crc32(struct.pack('<BQQQ', 0x02, 8 + 8 + 4, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self.stream.write(summary)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(
            self._records)
        self.stream.write(self._records.end())
        self.stream.write(MCAP_MAGIC)
        self.stream.close()
        self.write_metadata()
