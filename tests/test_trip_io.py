"""Trip CSV import and trip bag I/O (phev_core.trip_csv, phev_core.trip_bag)."""

import numpy as np
import pytest
from conftest import DATA, real_rows, write_csv

from phev_core.errors import InputError
from phev_core.trip import Trip
from phev_core.trip_bag import GPS_TOPIC, TWIST_TOPIC, bag_custom_data, read_trip_bag, write_trip_bag
from phev_core.trip_csv import CsvLayout, read_trip_csv


def test_csv_import_converts_units_and_integrates_distance(segment_csv):
    trip = read_trip_csv(segment_csv)
    rows = real_rows()
    speed_kmh = np.array([float(row[1]) for row in rows])
    np.testing.assert_allclose(trip.speed_mps, speed_kmh / 3.6)
    assert trip.time_s[0] == 0.0 and trip.duration_s == len(rows) - 1
    # 1 Hz samples: trapezoidal distance is the mean of neighbouring speeds, summed.
    expected = np.sum(0.5 * (speed_kmh[1:] + speed_kmh[:-1]) / 3.6)
    assert trip.length_m == pytest.approx(expected, rel=1e-12)
    assert np.all(np.diff(trip.distance_m) >= 0)
    # 2023-05-10 14:14:22.340281 China Standard Time (+08:00) = 06:14:22.340281 UTC
    assert trip.start_time_ns == 1683699262340281000


def test_distance_is_exact_for_constant_acceleration():
    time = np.linspace(0.0, 10.0, 11)
    trip = Trip('ramp', time, 2.0 * time, np.full(11, 57.7), np.full(11, 11.9), np.full(11, 20.0))
    assert trip.length_m == pytest.approx(0.5 * 2.0 * 10.0 ** 2)


def test_bag_round_trip_keeps_every_sample(tmp_path, segment_csv):
    trip = read_trip_csv(segment_csv)
    bag = write_trip_bag(trip, tmp_path / 'trip_bag', custom_data={'source': 'unit test'})
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
    back = read_trip_bag(bag)
    assert back.name == 'segment'
    assert back.start_time_ns == trip.start_time_ns
    for field in ('time_s', 'speed_mps', 'latitude_deg', 'longitude_deg', 'altitude_m', 'distance_m'):
        np.testing.assert_allclose(getattr(back, field), getattr(trip, field), rtol=0, atol=1e-9)
    assert bag_custom_data(bag)['source'] == 'unit test'


def test_bag_topics_and_schemas_read_by_the_mcap_reader(tmp_path, segment_csv):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    trip = read_trip_csv(segment_csv)
    bag = write_trip_bag(trip, tmp_path / 'trip_bag')
    with open(next(bag.glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[cid].topic: (summary.schemas[summary.channels[cid].schema_id].name, n)
                  for cid, n in summary.statistics.channel_message_counts.items()}
        speeds = [msg.twist.linear.x for _, channel, _, msg in reader.iter_decoded_messages()
                  if channel.topic == TWIST_TOPIC]
    n = len(trip.time_s)
    assert counts == {TWIST_TOPIC: ('geometry_msgs/msg/TwistStamped', n),
                      GPS_TOPIC: ('sensor_msgs/msg/NavSatFix', n)}
    np.testing.assert_allclose(speeds, trip.speed_mps)


def test_start_time_none_and_explicit(tmp_path, segment_csv):
    assert read_trip_csv(segment_csv, start_time='none').start_time_ns is None
    trip = read_trip_csv(segment_csv, start_time='2023-05-10T06:00:00+00:00')
    assert trip.start_time_ns == 1683698400 * 10 ** 9
    bag = write_trip_bag(read_trip_csv(segment_csv, start_time='none'), tmp_path / 'b')
    assert read_trip_bag(bag).start_time_ns is None


def test_other_column_names_and_units(tmp_path):
    rows = [[t * 1000, 10.0 + t, 57.7, 11.97, 100.0 + t] for t in range(5)]
    path = write_csv(tmp_path / 'mph.csv', rows, header='ms,v_mph,lat,lon,alt_ft', comment=None)
    layout = CsvLayout(time='ms', time_unit='ms', speed='v_mph', speed_unit='mph', latitude='lat',
                       longitude='lon', altitude='alt_ft', altitude_unit='ft')
    trip = read_trip_csv(path, layout=layout, start_time='none')
    np.testing.assert_allclose(trip.time_s, [0, 1, 2, 3, 4])
    np.testing.assert_allclose(trip.speed_mps, (10.0 + np.arange(5)) * 0.44704)
    np.testing.assert_allclose(trip.altitude_m, (100.0 + np.arange(5)) * 0.3048)


GOOD = [[0, 10.0, 43.9, 125.3, 213.0], [1, 12.0, 43.9, 125.3, 213.0], [2, 14.0, 43.9, 125.3, 214.0]]


def bad_rows(row, column, value):
    rows = [list(r) for r in GOOD]
    rows[row][column] = value
    return rows


@pytest.mark.parametrize('rows, header, field, value, words', [
    (GOOD, 't_s,speed_kmh,latitude_deg,altitude_m', 'longitude_deg', 't_s,speed_kmh,latitude_deg,altitude_m',
     'column missing'),
    (bad_rows(1, 1, 'fast'), None, 'speed_kmh', 'fast', 'not a number on line 4'),
    (bad_rows(2, 4, 'nan'), None, 'altitude_m', float('nan'), 'not a finite number at line 5'),
    (bad_rows(1, 1, -3.0), None, 'speed_kmh', -3.0, 'outside the plausible range [0, 252] km/h at line 4'),
    (bad_rows(1, 1, 300.0), None, 'speed_kmh', 300.0, 'outside the plausible range [0, 252] km/h at line 4'),
    (bad_rows(2, 0, 0), None, 't_s', 0.0, 'time goes backwards at line 5'),
    (bad_rows(2, 0, 1), None, 't_s', 1.0, 'time repeats at line 5'),
    (bad_rows(0, 2, 91.0), None, 'latitude_deg', 91.0, 'outside the plausible range [-90, 90] deg at line 3'),
    (bad_rows(2, 3, -181.0), None, 'longitude_deg', -181.0, 'outside the plausible range [-180, 180] deg at line 5'),
    ([r[:3] for r in GOOD[:1]] + GOOD[1:], None, 'longitude_deg', '', 'cell missing on line 3'),
])
def test_bad_csv_names_file_field_and_value(tmp_path, rows, header, field, value, words):
    kwargs = {} if header is None else {'header': header}
    path = write_csv(tmp_path / 'bad.csv', rows, **kwargs)
    with pytest.raises(InputError) as caught:
        read_trip_csv(path)
    error = caught.value
    assert error.source == str(path) and error.field == field
    if isinstance(value, float) and np.isnan(value):
        assert np.isnan(error.value)
    else:
        assert error.value == value
    assert words in str(error) and str(path) in str(error)


def test_empty_and_header_only_csv(tmp_path):
    empty = tmp_path / 'empty.csv'
    empty.write_text('')
    with pytest.raises(InputError, match=r'empty\.csv: header .*empty file'):
        read_trip_csv(empty)
    header_only = write_csv(tmp_path / 'header.csv', [])
    with pytest.raises(InputError, match=r'header\.csv: rows = 0: no data rows'):
        read_trip_csv(header_only)


def test_missing_start_time_is_an_error_that_says_what_to_do(tmp_path):
    path = write_csv(tmp_path / 'no_start.csv', GOOD, comment='# MOTIVES-LAB trip 026; logged start 57:55.8')
    with pytest.raises(InputError, match=r"start_time = '# MOTIVES-LAB trip 026.*--start-time"):
        read_trip_csv(path)
    assert read_trip_csv(path, start_time='none').start_time_ns is None


def test_not_a_bag(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not an mcap file at all' * 10)
    with pytest.raises(InputError, match=r'junk\.mcap: bag .*not a readable rosbag2 MCAP bag'):
        read_trip_bag(junk)
    folder = tmp_path / 'folder'
    folder.mkdir()
    with pytest.raises(InputError, match=r'folder: bag .*not a readable rosbag2 MCAP bag'):
        read_trip_bag(folder)
    with pytest.raises(InputError, match=r'nowhere: bag .*does not exist'):
        read_trip_bag(tmp_path / 'nowhere')


def test_bag_without_twist_topic(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from phev_core.bag_types import typestore

    store = typestore()
    NavSatFix = store.types['sensor_msgs/msg/NavSatFix']
    msg = NavSatFix(header=store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='gps'),
        status=store.types['sensor_msgs/msg/NavSatStatus'](status=0, service=1),
        latitude=43.9, longitude=125.3, altitude=200.0, position_covariance=np.zeros(9),
        position_covariance_type=0)
    path = tmp_path / 'gps_only'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(GPS_TOPIC, 'sensor_msgs/msg/NavSatFix', typestore=store)
        writer.write(conn, 10 ** 9, store.serialize_cdr(msg, 'sensor_msgs/msg/NavSatFix'))
    with pytest.raises(InputError) as caught:
        read_trip_bag(path)
    assert caught.value.field == TWIST_TOPIC and caught.value.value == [GPS_TOPIC]
    assert 'topic missing' in str(caught.value) and 'gps_only' in str(caught.value)


def test_truncated_mcap(tmp_path, segment_csv):
    bag = write_trip_bag(read_trip_csv(segment_csv), tmp_path / 'full')
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    with pytest.raises(InputError, match=r'full: bag .*not a readable rosbag2 MCAP bag'):
        read_trip_bag(bag)


def test_write_is_atomic_and_never_overwrites_without_force(tmp_path, segment_csv, monkeypatch):
    import phev_core.trip_bag as trip_bag

    trip = read_trip_csv(segment_csv)
    target = tmp_path / 'trip'
    write_trip_bag(trip, target)
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    with pytest.raises(InputError, match='exists already; use --force'):
        write_trip_bag(trip, target)
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before

    def failing_write(*args):
        raise RuntimeError('disk full')
    monkeypatch.setattr(trip_bag, '_write', failing_write)
    with pytest.raises(RuntimeError):
        write_trip_bag(trip, target, force=True)
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    with pytest.raises(RuntimeError):
        write_trip_bag(trip, tmp_path / 'new')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['segment.csv', 'trip']
    monkeypatch.undo()
    shorter = Trip('short', trip.time_s[:10], trip.speed_mps[:10], trip.latitude_deg[:10],
                   trip.longitude_deg[:10], trip.altitude_m[:10])
    write_trip_bag(shorter, target, force=True)
    assert len(read_trip_bag(target).time_s) == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ['segment.csv', 'trip']


def test_real_trip_file_reads_whole(tmp_path):
    trip = read_trip_csv(DATA / 'trip_021.csv')
    assert len(trip.time_s) == 938 and 14.0e3 < trip.length_m < 14.5e3


def test_a_byte_order_mark_is_dropped_and_a_duplicated_column_is_refused(tmp_path, segment_csv):
    """A spreadsheet's UTF-8 BOM used to hide the comment line (so no start time was found);
    a header that names a needed column twice was read from its first one, silently."""
    plain = read_trip_csv(segment_csv)
    marked = tmp_path / 'bom.csv'
    marked.write_bytes(b'\xef\xbb\xbf' + segment_csv.read_bytes())
    with_bom = read_trip_csv(marked, name=plain.name)
    assert with_bom.start_time_ns == plain.start_time_ns and np.array_equal(with_bom.speed_mps, plain.speed_mps)
    rows = [row + [row[1]] for row in real_rows(20)]
    doubled = write_csv(tmp_path / 'twice.csv', rows, header='t_s,speed_kmh,latitude_deg,longitude_deg,altitude_m,'
                                                             'speed_kmh')
    with pytest.raises(InputError) as error:
        read_trip_csv(doubled)
    assert 'speed_kmh' in str(error.value) and 'named 2 times in the header (columns 2, 6)' in str(error.value)
