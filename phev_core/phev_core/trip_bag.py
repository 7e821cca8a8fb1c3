"""Trip bags: a logged trip as a rosbag2 MCAP directory, as a car's logger records it.

Speed on /vehicle/twist (geometry_msgs/TwistStamped, twist.linear.x in m/s) and GPS
fixes with altitude on /gps/fix (sensor_msgs/NavSatFix), both stamped with the log's
time. Bags are written to a temporary directory beside the target and moved into
place only when complete, so a failed write leaves nothing behind.
"""

import os
import shutil
import struct
import tempfile
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from phev_core.bag_reader import metadata_loader
from phev_core.bag_types import qos, typestore
from phev_core.bag_writer import BagWriter
from phev_core.errors import InputError
from phev_core.output import is_bag
from phev_core.trip import PLAUSIBLE, Trip, check_plausible, validate_trip_samples

TWIST_TOPIC = '/vehicle/twist'
GPS_TOPIC = '/gps/fix'
TWIST_TYPE = 'geometry_msgs/msg/TwistStamped'
GPS_TYPE = 'sensor_msgs/msg/NavSatFix'
# custom_data keys in metadata.yaml
KEY_TRIP_NAME = 'phev.trip_name'
KEY_START_TIME_KNOWN = 'phev.start_time_known'


def write_trip_bag(trip, path, *, custom_data=None, force=False):
    """Write ``trip`` as a rosbag2 MCAP directory at ``path``; returns the path.

    An existing bag is replaced only with ``force``; either way nothing is half-written.
    ``custom_data`` (str -> str) goes into metadata.yaml, e.g. provenance.
    """
    path = Path(path)
    if path.exists() and not force:
        raise InputError(path, 'output', str(path), "exists already; use --force to replace it")
    if path.exists() and not is_bag(path):
        raise InputError(path, 'output', str(path), "is not a rosbag2 bag; --force replaces only bags, "
                                                    "so it is left as it is")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(path, 'output', str(path), f"cannot create its folder: {error.strerror or error}") from None
    try:
        scratch = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', dir=path.parent))
    except OSError as error:
        raise InputError(path, 'output', str(path), f"cannot write beside it: {error.strerror or error}") from None
    try:
        staged = scratch / path.name
        _write(trip, staged, custom_data or {})
        if path.exists():
            os.replace(path, scratch / 'replaced')
        os.replace(staged, path)
    except OSError as error:          # disk full, permissions: nothing half-written is left
        raise InputError(path, 'output', str(path), f"cannot be written: {error.strerror or error}") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return path


def _write(trip, bag_dir, custom_data):
    store = typestore()
    Twist, Vector3 = store.types['geometry_msgs/msg/Twist'], store.types['geometry_msgs/msg/Vector3']
    TwistStamped = store.types[TWIST_TYPE]
    NavSatFix, NavSatStatus = store.types[GPS_TYPE], store.types['sensor_msgs/msg/NavSatStatus']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    no_covariance = np.zeros(9)
    fix_status = NavSatStatus(status=NavSatStatus.STATUS_FIX, service=NavSatStatus.SERVICE_GPS)

    custom = {KEY_TRIP_NAME: trip.name, KEY_START_TIME_KNOWN: 'true' if trip.start_time_ns is not None else 'false',
              **custom_data}
    topics = {TWIST_TOPIC: (TWIST_TYPE, qos()), GPS_TOPIC: (GPS_TYPE, qos())}
    with BagWriter(bag_dir, topics, custom, library='phev_core trip_bag') as writer:
        for stamp, speed, lat, lon, alt in zip(trip.stamps_ns().tolist(), trip.speed_mps.tolist(),
                                               trip.latitude_deg.tolist(), trip.longitude_deg.tolist(),
                                               trip.altitude_m.tolist()):
            time = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
            twist = TwistStamped(
                header=Header(stamp=time, frame_id='base_link'),
                twist=Twist(linear=Vector3(x=speed, y=0.0, z=0.0), angular=zero))
            fix = NavSatFix(
                header=Header(stamp=time, frame_id='gps'), status=fix_status,
                latitude=lat, longitude=lon, altitude=alt, position_covariance=no_covariance,
                position_covariance_type=NavSatFix.COVARIANCE_TYPE_UNKNOWN)
            writer.write(TWIST_TOPIC, store.serialize_cdr(twist, TWIST_TYPE), stamp)
            writer.write(GPS_TOPIC, store.serialize_cdr(fix, GPS_TYPE), stamp)


def read_trip_bag(path, name=None, plausibility=PLAUSIBLE):
    """Read a trip bag (rosbag2 directory, or a bare .mcap file) into a Trip.

    Speed comes from /vehicle/twist; GPS position and altitude from /gps/fix, fixes
    without a valid fix dropped, interpolated onto the speed samples' stamps. The trip
    must pass ``check_plausible`` with ``plausibility`` (None: not checked). Every
    command reads trip bags here: metadata.yaml's custom_data is checked (``bag_custom_data``),
    and a message that is not valid CDR of its type is refused naming its topic, index
    and log time.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, 'bag', str(path), "does not exist")
    custom = bag_custom_data(path)
    samples = _samples_as_arrays(path)
    if samples is None:
        samples = _samples_one_by_one(path)
    twist_stamps, speeds, fix_stamps, fixes = samples
    if not len(twist_stamps):
        raise InputError(path, TWIST_TOPIC, 0, "no messages")
    if not len(fixes):
        raise InputError(path, GPS_TOPIC, 0, "no messages with a valid fix")
    twist_order = np.argsort(twist_stamps, kind='stable')
    stamps = np.asarray(twist_stamps, dtype=np.int64)[twist_order]
    fix_order = np.argsort(fix_stamps, kind='stable')
    fix_times = np.asarray(fix_stamps, dtype=np.int64)[fix_order]
    fix_values = np.asarray(fixes, dtype=float).reshape(-1, 3)[fix_order]
    start = int(stamps[0])
    time_s = (stamps - start) * 1e-9
    fix_time_s = (fix_times - start) * 1e-9
    arrays = {'time_s': time_s, 'speed_mps': np.asarray(speeds, dtype=float)[twist_order]}
    for column, field in enumerate(('latitude_deg', 'longitude_deg', 'altitude_m')):
        arrays[field] = np.interp(time_s, fix_time_s, fix_values[:, column])
    validate_trip_samples(path, arrays,
                          labels={'time_s': f'{TWIST_TOPIC} header.stamp',
                                  'speed_mps': f'{TWIST_TOPIC} twist.linear.x',
                                  'latitude_deg': f'{GPS_TOPIC} latitude',
                                  'longitude_deg': f'{GPS_TOPIC} longitude',
                                  'altitude_m': f'{GPS_TOPIC} altitude'},
                          where=lambda i: f"{TWIST_TOPIC} message {i} (t = {time_s[i]:.3f} s)")
    known = custom.get(KEY_START_TIME_KNOWN, 'true') == 'true'
    trip = Trip(name=name or custom.get(KEY_TRIP_NAME) or path.stem, start_time_ns=start if known else None,
                source=str(path), **arrays)
    return check_plausible(trip, plausibility)


def _samples_as_arrays(path):
    """(twist stamps ns, speeds, valid fixes' stamps ns, fixes (n, 3)) of a closed bag whose
    two topics each hold messages of one size, little-endian CDR: decoded as whole arrays
    (phev_core.cdr_layout), no Python per message. None where that does not apply: the
    bag is then read one message at a time, which names a bad message."""
    from phev_core.bag_reader import topic_rows
    from phev_core.cdr_layout import ENCAPSULATION_CDR_LE, MessageLayout

    store = typestore()
    decoded = []
    for topic, msgtype in ((TWIST_TOPIC, TWIST_TYPE), (GPS_TOPIC, GPS_TYPE)):
        found = topic_rows(path, topic, msgtype)
        if found is None:
            return None
        rows = found[0]
        try:
            layout = MessageLayout.of_message(msgtype, rows[0].tobytes(), store)
            messages = layout.decode(rows)
        except (ValueError, UnicodeDecodeError, IndexError):
            return None
        if np.any(rows[:, :4] != np.frombuffer(ENCAPSULATION_CDR_LE, np.uint8)):
            return None
        decoded.append(messages)
    twist, fix = decoded
    stamp = lambda m: m['header.stamp.sec'].astype(np.int64) * 1_000_000_000 + m['header.stamp.nanosec']
    valid = fix['status.status'] >= 0                     # NavSatStatus.STATUS_FIX and better
    fixes = np.column_stack((fix['latitude'], fix['longitude'], fix['altitude']))[valid]
    return stamp(twist), twist['twist.linear.x'].astype(float), stamp(fix)[valid], fixes


def _samples_one_by_one(path):
    """What ``_samples_as_arrays`` gives, read with rosbags one message at a time."""
    store = typestore()
    twist_stamps, speeds, fix_stamps, fixes = [], [], [], []
    try:
        with Reader(path) as reader:
            topics = {conn.topic: conn for conn in reader.connections}
            if TWIST_TOPIC not in topics:
                raise InputError(path, TWIST_TOPIC, sorted(topics), "topic missing from the bag")
            if GPS_TOPIC not in topics:
                raise InputError(path, GPS_TOPIC, sorted(topics), "topic missing from the bag")
            for topic, expected in ((TWIST_TOPIC, TWIST_TYPE), (GPS_TOPIC, GPS_TYPE)):
                if topics[topic].msgtype != expected:
                    raise InputError(path, topic, topics[topic].msgtype, f"expected type {expected}")
            counts = {TWIST_TOPIC: 0, GPS_TOPIC: 0}
            for conn, log_time, raw in reader.messages(connections=[topics[TWIST_TOPIC], topics[GPS_TOPIC]]):
                index = counts[conn.topic]
                counts[conn.topic] += 1
                try:
                    msg = store.deserialize_cdr(raw, conn.msgtype)
                except Exception as error:          # foreign bytes: any failure of the decoder is the bag's
                    raise InputError(path, conn.topic, f"message {index} at log time {log_time} ns",
                                     f"not a valid {conn.msgtype} CDR message ({len(raw)} bytes; "
                                     f"{type(error).__name__}: {error})") from None
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                if conn.topic == TWIST_TOPIC:
                    twist_stamps.append(stamp)
                    speeds.append(msg.twist.linear.x)
                elif msg.status.status >= msg.status.STATUS_FIX:
                    fix_stamps.append(stamp)
                    fixes.append((msg.latitude, msg.longitude, msg.altitude))
    except InputError:
        raise
    except (ReaderError, OSError, struct.error, EOFError, ValueError, KeyError, IndexError) as error:
        raise InputError(path, 'bag', str(path),
                         f"not a readable rosbag2 MCAP bag ({type(error).__name__}: {error})") from None
    return twist_stamps, speeds, fix_stamps, fixes


def bag_custom_data(path):
    """The custom_data of a bag directory's metadata.yaml (empty for a bare .mcap), as
    str -> str. A custom_data that is not a mapping of plain values, or a
    phev.start_time_known that is neither 'true' nor 'false', is refused naming the key."""
    metadata_path = Path(path) / 'metadata.yaml'
    if not metadata_path.is_file():
        return {}
    try:
        info = yaml.load(metadata_path.read_text(encoding='utf-8'), Loader=metadata_loader())
    except (yaml.YAMLError, UnicodeDecodeError, OSError, ValueError, RecursionError) as error:
        # ValueError: an integer of thousands of digits; RecursionError: nesting thousands deep
        raise InputError(metadata_path, 'file', str(metadata_path),
                         f"not a readable rosbag2 metadata file ({type(error).__name__})") from None
    info = info.get('rosbag2_bagfile_information') if isinstance(info, dict) else None
    if not isinstance(info, dict):
        raise InputError(metadata_path, 'rosbag2_bagfile_information', type(info).__name__,
                         "missing or not a mapping")
    custom = info.get('custom_data') or {}
    if not isinstance(custom, dict):
        raise InputError(metadata_path, 'custom_data', type(custom).__name__,
                         "must be a mapping of keys to plain values (rosbag2: map<string, string>)")
    plain = (str, int, float, bool)
    for key, value in custom.items():
        if not isinstance(key, plain) or not isinstance(value, plain):
            shown = type(value).__name__ if isinstance(key, plain) else type(key).__name__
            raise InputError(metadata_path, f"custom_data.{key}", shown,
                             "keys and values must be plain text or numbers (rosbag2: map<string, string>)")
    custom = {str(key): str(value) for key, value in custom.items()}
    if custom.get(KEY_START_TIME_KNOWN, 'true') not in ('true', 'false'):
        raise InputError(metadata_path, f"custom_data.{KEY_START_TIME_KNOWN}", custom[KEY_START_TIME_KNOWN],
                         "must be 'true' or 'false'")
    return custom
