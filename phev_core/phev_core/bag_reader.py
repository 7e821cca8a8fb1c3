"""Reading the messages of a rosbag2 MCAP bag, also one whose writer was killed.

A closed bag is read with rosbags (metadata.yaml and the MCAP summary). A bag whose
writer died (SIGKILL, power loss) has no MCAP summary or footer: its complete chunks are
then read in order with the mcap stream reader, up to the first incomplete record, and
``BagMessages.recovered`` says so.
"""

from pathlib import Path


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
                info = yaml.safe_load(metadata.read_text())['rosbag2_bagfile_information']
                files = [self.path / name for name in info.get('relative_file_paths') or []]
                if files and all(f.is_file() for f in files):
                    return files
            except (yaml.YAMLError, KeyError, TypeError):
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
