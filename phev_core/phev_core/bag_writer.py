"""rosbag2 MCAP bags as ROS 2 Jazzy's rosbag2 writes them, for every bag the project
writes (trip bags, plan bags, run bags).

A bag is a directory ``<name>/`` with ``<name>_0.mcap`` (what rosbag2 names the first
file; ``ros2 bag reindex`` looks for ``.+_(\\d+)\\.mcap``) and ``metadata.yaml``
(version 9, ros_distro jazzy). In the MCAP file: the profile 'ros2', one ros2msg schema
per type with the full definition, channels whose metadata carry
``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01) as rosbag2_storage_mcap writes
them, and at close the 'rosbag2' metadata record holding the serialized bag metadata,
so a bare .mcap keeps the custom data.

Messages come one at a time (``write``: the recorder, trip and plan bags) or as whole
arrays of fixed-size messages (``write_rows``: the library engine's run bags, 100 Hz
states and commands built by numpy, phev_core.cdr_layout). Both go into the same
uncompressed chunks with a message index per channel, and a summary (schemas, channels,
statistics, chunk and metadata indexes, summary offsets) at close: the records are
mcap's own (mcap.records), only the message records of ``write_rows`` are laid out by
numpy, 10-20x faster than one Python call per message.

Durability: small chunks (``chunk_bytes``, 64 KiB by default) are written and flushed
as they fill, and metadata.yaml is written at open and rewritten at close, so a closed
bag is complete and a killed writer leaves a file whose complete chunks can be
recovered (phev_core.bag_reader).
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


class BagWriter:
    """Writes serialized (CDR) messages of known types into a rosbag2 MCAP directory."""

    def __init__(self, path, topics, custom_data=None, chunk_bytes=CHUNK_BYTES, library='phev_core bag_writer',
                 bag_name=None):
        """``topics``: topic name -> (type name, QoS as phev_core.bag_types.qos). ``path``
        must not exist yet (callers decide what may be replaced). ``bag_name``: the name the
        MCAP file is named after, where the bag is written under a temporary folder name and
        renamed once closed (default: the folder's)."""
        from mcap.records import Channel, Header, Schema
        from mcap.data_stream import RecordBuilder
        from rosbags.rosbag2.metadata import dump_qos_v9

        from phev_core.bag_types import typestore

        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=False)
        self.file_name = mcap_file_name(bag_name or self.path)
        self.stream = open(self.path / self.file_name, 'wb')
        self.chunk_bytes = chunk_bytes
        self._records = RecordBuilder()
        self._schemas, self._channels = [], []
        self._chunk_indexes, self._metadata_indexes = [], []
        self._chunk = bytearray()                 # message records of the chunk being filled
        self._chunk_index = {}                    # channel id -> [(log time, offset in chunk)]
        self._chunk_times = None                  # (first, last) log time in the chunk
        self._channel_counts = {}                 # channel id -> messages, in the order of their first
        self.chunk_count = 0
        self.stream.write(MCAP_MAGIC)
        Header(profile='ros2', library=library).write(self._records)
        store = typestore()
        self.topics = {}
        self.counts = {}
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for topic, (msgtype, qos) in topics.items():
            definition, _ = store.generate_msgdef(msgtype, ros_version=2)
            schema = Schema(id=len(self._schemas) + 1, name=msgtype, encoding='ros2msg', data=definition.encode())
            rihs = store.hash_rihs01(msgtype)
            qos_text = _yaml_text(dump_qos_v9([qos]))
            channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding='cdr', schema_id=schema.id,
                              metadata={'offered_qos_profiles': qos_text, 'topic_type_hash': rihs})
            # as mcap's own writer does: schema and channel records open the first chunk
            self._chunk += self._record_bytes(schema) + self._record_bytes(channel)
            self._schemas.append(schema)
            self._channels.append(channel)
            self.topics[topic] = (channel.id, msgtype, qos, rihs)
            self.counts[topic] = 0
        self.stream.write(self._records.end())
        self.stream.flush()
        self._chunk_messages = 0
        self.first, self.last = None, None
        self.closed = False
        self.write_metadata()

    def write(self, topic, raw, log_time_ns=None):
        """Add one message; ``log_time_ns`` None: the message's header stamp."""
        if self.closed:
            return
        channel = self.topics[topic][0]
        stamp = header_stamp_ns(raw) if log_time_ns is None else int(log_time_ns)
        self._chunk_index.setdefault(channel, []).append((stamp, len(self._chunk)))
        self._chunk += _MESSAGE_HEAD.pack(MESSAGE_OPCODE, MESSAGE_FIXED + len(raw), channel,
                                          self.counts[topic] & 0xFFFFFFFF,
                                          stamp, stamp)
        self._chunk += raw
        self._chunk_messages += 1
        self._count(topic, channel, 1, stamp, stamp)
        times = self._chunk_times
        self._chunk_times = (stamp, stamp) if times is None else (min(times[0], stamp), max(times[1], stamp))
        if len(self._chunk) > self.chunk_bytes:
            self._finish_chunk()

    def write_rows(self, columns):
        """Add ``n`` rows of fixed-size messages, each row one message per column in column
        order (e.g. the state of step k, then the command answering it). ``columns``:
        [(topic, payloads, log times ns as int array (n,))], payloads a uint8 array (n, size)
        or phev_core.cdr_layout.EncodedRows (encoded block by block straight into the chunk
        buffer), every column the same n and its log times non-decreasing. Each block of
        rows is a chunk of its own, written from the numpy buffer without further copies."""
        if self.closed or not columns:
            return
        self._finish_chunk()                      # what came one at a time goes first
        if self._chunk:                           # schemas and channels without a message yet
            self.stream.write(self._chunk)
            self._chunk = bytearray()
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
                self._count(topic, channel, end - begin, int(times[0]), int(times[-1]))
                first = int(times[0]) if first is None else min(first, int(times[0]))
                last = int(times[-1]) if last is None else max(last, int(times[-1]))
            self._write_chunk(memoryview(part).cast('B'), indexes, (first, last))

    @staticmethod
    def _record_bytes(record):
        from mcap.data_stream import RecordBuilder

        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def _count(self, topic, channel, n, first, last):
        self.counts[topic] += n
        self._channel_counts[channel] = self._channel_counts.get(channel, 0) + n
        self.first = first if self.first is None else min(self.first, first)
        self.last = last if self.last is None else max(self.last, last)

    def _finish_chunk(self):
        """The chunk of single messages in progress to the file (none without a message)."""
        if not self._chunk_messages:
            return
        indexes = {channel: np.asarray(entries, '<u8').reshape(-1, 2) for channel, entries in self._chunk_index.items()}
        self._write_chunk(self._chunk, indexes, self._chunk_times)
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_times = None
        self._chunk_messages = 0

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
        text = _yaml_text({'rosbag2_bagfile_information': self.metadata()})
        temporary = self.path / 'metadata.yaml.tmp'
        temporary.write_text(text)
        temporary.replace(self.path / 'metadata.yaml')

    def close(self):
        """Finish the MCAP file (the last chunk, the 'rosbag2' metadata record, the summary
        and footer) and metadata.yaml."""
        from mcap.records import DataEnd, Footer, Metadata, MetadataIndex, Statistics, SummaryOffset

        if self.closed:
            return
        self.closed = True
        # the byte order of mcap.Writer's add_metadata then finish: the metadata record, then
        # the last chunk (still being filled when the metadata went out)
        serialized = _yaml_text({'rosbag2_bagfile_information': self.metadata()})
        metadata_offset = self.stream.tell()
        Metadata(name='rosbag2', metadata={'serialized_metadata': serialized, 'ROS_DISTRO': ROS_DISTRO}).write(
            self._records)
        self._metadata_indexes.append(MetadataIndex(offset=metadata_offset, length=self._records.count,
                                                    name='rosbag2'))
        self.stream.write(self._records.end())
        self._finish_chunk()
        DataEnd(data_section_crc=0).write(self._records)
        self.stream.write(self._records.end())
        summary_start = self.stream.tell()
        statistics = Statistics(
            message_count=sum(self._channel_counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=1, chunk_count=self.chunk_count,
            message_start_time=self.first or 0, message_end_time=self.last or 0,
            channel_message_counts=dict(self._channel_counts))
        groups = [(0x03, self._schemas), (0x04, self._channels), (0x0B, [statistics]),
                  (0x08, self._chunk_indexes), (0x0A, []), (0x0D, self._metadata_indexes)]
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

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
