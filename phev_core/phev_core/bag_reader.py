"""Reading the messages of a rosbag2 MCAP bag, also one whose writer was killed.

A closed bag is read with rosbags (metadata.yaml and the MCAP summary). A bag whose
writer died (SIGKILL, power loss) has no MCAP summary or footer: its complete chunks are
then read in order with the mcap stream reader, up to the first incomplete record, and
``BagMessages.recovered`` says so.
"""

from pathlib import Path


def metadata_loader():
    """The safe YAML loader for metadata.yaml: libyaml's where PyYAML has it (the same data, 5x faster)."""
    import yaml

    return getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class BagMessages:
    """Iterate (topic, type name, log time ns, raw CDR) over a bag directory or .mcap file."""

    def __init__(self, path):
        self.path = Path(path)
        self.recovered = ''          # set when the bag was read without its summary

    def mcap_files(self):
        if self.path.is_file():
            return [self.path]
        import yaml

        metadata = self.path / 'metadata.yaml'
        if metadata.is_file():
            try:
                info = yaml.load(metadata.read_text(), Loader=metadata_loader())['rosbag2_bagfile_information']
                files = [self.path / name for name in info.get('relative_file_paths') or []]
                if files and all(f.is_file() for f in files):
                    return files
            except (yaml.YAMLError, KeyError, TypeError, ValueError, RecursionError):
                pass
        return sorted(self.path.glob('*.mcap'))

    def __iter__(self):
        from rosbags.rosbag2 import Reader

        yielded = False
        try:
            with Reader(self.path) as reader:
                for connection, timestamp, raw in reader.messages():
                    yielded = True
                    yield connection.topic, connection.msgtype, timestamp, raw
            return
        except Exception as error:       # no summary (killed writer), or a damaged file
            if yielded:
                raise
            first_error = f"{type(error).__name__}: {error}"
        yield from self._stream(first_error)

    def _stream(self, first_error):
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas, channels, count = {}, {}, 0
        for path in self.mcap_files():
            with open(path, 'rb') as stream:
                try:
                    for record in StreamReader(stream).records:
                        if isinstance(record, Schema):
                            schemas[record.id] = record.name
                        elif isinstance(record, Channel):
                            channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
                        elif isinstance(record, Message) and record.channel_id in channels:
                            topic, msgtype = channels[record.channel_id]
                            count += 1
                            yield topic, msgtype, record.log_time, record.data
                except Exception:            # the first incomplete record: the end of what was written
                    pass
        self.recovered = (f"the bag was not closed ({first_error}); recovered {count} messages "
                          f"up to the last complete chunk")


def topic_rows(path, topic, msgtype=None):
    """The messages of ``topic`` (a phev_core.topics.Topic, or a recorded name) of type
    ``msgtype`` (None: any) in a closed rosbag2 MCAP bag as
    one uint8 array (n, size) and their log times, read chunk by chunk through the MCAP
    summary and message indexes (no Python per message): the fast path for the 100 Hz
    topics of a run bag. None when it does not apply (no summary, a compressed chunk, or
    messages of different sizes): read the bag with ``BagMessages`` then."""
    import struct

    import numpy as np
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    files = BagMessages(path).mcap_files()
    if len(files) != 1:
        return None
    try:
        with open(files[0], 'rb') as stream:
            summary = make_reader(stream).get_summary()
            if summary is None:
                return None
            matches = topic.matches if hasattr(topic, 'matches') else str(topic).__eq__
            channels = [c.id for c in summary.channels.values() if matches(c.topic)]
            if len(channels) != 1:
                return None
            schema = summary.schemas.get(summary.channels[channels[0]].schema_id)
            if msgtype is not None and (schema is None or schema.name != msgtype):
                return None
            channel = channels[0]
            pieces, times = [], []
            for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
                if channel not in index.message_index_offsets:
                    continue
                if index.compression:
                    return None
                stream.seek(index.message_index_offsets[channel])
                opcode, _, _, length = struct.unpack('<BQHI', stream.read(15))
                entries = np.frombuffer(stream.read(length), '<u8').reshape(-1, 2)
                stream.seek(index.chunk_start_offset)
                head = stream.read(9 + 8 + 8 + 8 + 4)
                compression_length = struct.unpack_from('<I', stream.read(4))[0]
                stream.read(compression_length + 8)
                data = np.frombuffer(stream.read(index.uncompressed_size), np.uint8)
                offsets = entries[:, 1].astype(np.int64)
                lengths = data[offsets[:, None] + 1 + np.arange(8)].copy().view('<u8').ravel()
                if opcode != 0x07 or len(head) != 37 or np.any(lengths != lengths[0]) or \
                        (pieces and lengths[0] - 22 != pieces[0].shape[1]):
                    return None
                size = int(lengths[0]) - 22
                starts = offsets + 9 + 22
                steps = np.diff(starts)
                if steps.size and np.all(steps == steps[0]) and steps[0] >= size:
                    # evenly spaced (a chunk of rows written together): a strided view, one copy
                    rows = np.lib.stride_tricks.as_strided(data[starts[0]:], (starts.size, size), (int(steps[0]), 1))
                    pieces.append(rows.copy())
                else:
                    pieces.append(data[starts[:, None] + np.arange(size)])
                times.append(entries[:, 0].astype(np.int64))
    except (McapError, OSError, ValueError, IndexError, struct.error):
        return None
    if not pieces:
        return None
    return np.concatenate(pieces), np.concatenate(times)
