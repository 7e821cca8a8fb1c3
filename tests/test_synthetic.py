"""Synthetic Gothenburg-scale commute (phev_core.synthetic, synth_trips): SYNTHETIC data."""

import subprocess
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

from conftest import BAGS
from phev_core.scenario import load_scenario
from phev_core.synthetic import ACCELERATION_SPEED_MPS, DECELERATION_SPEED_MPS, DRIVER_FACTOR, DRIVING_STYLES, \
    load_route_description, synthetic_trip
from phev_core.trip_bag import bag_custom_data, read_trip_bag

SYNTH = Path(get_package_prefix('phev_core')) / 'lib' / 'phev_core' / 'synth_trips'
ROUTE = Path(get_package_share_directory('phev_core')) / 'config' / 'gothenburg_commute.yaml'


def generate(out, seed):
    result = subprocess.run([str(SYNTH), '--out', str(out), '--seed', str(seed), '--trips', '2', '--compare',
                             str(out.parent / 'nothing')], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return {p.name: p.read_bytes() for p in sorted(out.glob('*/*.mcap'))}


def test_same_seed_same_bags_other_seed_other_trips(tmp_path):
    first, again, other = generate(tmp_path / 'a', 7), generate(tmp_path / 'b', 7), generate(tmp_path / 'c', 8)
    assert first == again and len(first) == 2
    assert first != other
    custom = bag_custom_data(tmp_path / 'a' / 'synthetic_00')
    assert custom['synthetic'] == 'true' and custom['generator.seed'] == '7' and custom['generator.version'] == '3'
    assert 'SYNTHETIC' in custom['source']


@pytest.mark.parametrize('departure', ['free', 'dense', 'queue'])
def test_physical_plausibility(departure):
    route = load_route_description(ROUTE)
    trip, meta = synthetic_trip(route, 11, 3, departure)
    v = trip.speed_mps
    a = np.diff(v) / np.diff(trip.time_s)
    v_mid = 0.5 * (v[1:] + v[:-1])
    # 1 Hz means of a 10 Hz drive: within the generator's limits of the road driven (the most
    # generous of the two ends' sections), which fall with speed
    styles = [DRIVING_STYLES[route.section_at(z).road] for z in trip.distance_m]
    accel = np.maximum([s.accel_max_mps2 for s in styles[:-1]], [s.accel_max_mps2 for s in styles[1:]])
    decel = np.maximum([s.decel_max_mps2 for s in styles[:-1]], [s.decel_max_mps2 for s in styles[1:]])
    assert np.all(a <= accel * (1 - np.minimum(v[:-1], v[1:]) / ACCELERATION_SPEED_MPS) + 0.05)
    assert np.all(a >= -decel * (1 - np.minimum(v[:-1], v[1:]) / DECELERATION_SPEED_MPS) - 0.05)
    limits = np.array([route.limit_at(z) for z in trip.distance_m])
    noise = np.array([s.noise_limit_mps for s in styles])
    assert np.all(v <= limits * DRIVER_FACTOR[3] + noise + 1e-6)
    assert trip.length_m == pytest.approx(route.length_m, rel=0.01)
    assert 45e3 <= route.length_m <= 60e3
    assert np.all(np.abs(trip.altitude_m - np.round(trip.altitude_m)) == 0)    # whole-metre GPS altitude
    assert v_mid.max() > 25.0 and np.sum(v < 0.5) > 10                        # a motorway and some stops
    # GPS altitude error is a few metres all along, at the ends too (version 1 drifted 17-18 m there)
    error = trip.altitude_m - np.array([route.altitude_at(z) for z in np.interp(
        trip.time_s, trip.time_s, trip.distance_m)])
    error -= np.median(error)                                                    # the trip's offset
    assert np.abs(error[:15]).max() < 8.0 and np.abs(error[-15:]).max() < 8.0


def test_shipped_synthetic_route_exceeds_the_electric_range():
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig, simulate
    from phev_plant_sim.rule_controller import RuleController

    scenario = load_scenario(BAGS / 'gothenburg_commute' / 'scenario.yaml')
    assert scenario.synthetic and 'SYNTHETIC' in scenario.description
    assert len(scenario.training) == 5 and len(scenario.validation) == 5
    vehicle = load_vehicle(default_vehicle_path())
    trip = read_trip_bag(scenario.validation[0])
    result = simulate(vehicle, trip, RuleController(vehicle, charge_sustain_soc=scenario.final_soc),
                      PlantConfig(initial_soc=scenario.initial_soc), trace_every=100)
    soc, position = np.array(result.trace['soc']), np.array(result.trace['position_m'])
    assert soc.min() <= scenario.final_soc                                     # depleted before the end
    assert position[np.argmax(soc <= scenario.final_soc)] < 0.8 * result.distance_m


def test_driving_statistics_split_by_road_class_by_hand():
    from phev_core.synthetic import driving_statistics
    from phev_core.trip import Trip

    speed = np.array([0, 0, 10, 10, 10, 30, 30, 30, 0], float)        # m/s at 1 Hz
    n = len(speed)
    trip = Trip('hand', np.arange(n, dtype=float), speed, np.full(n, 57.7), np.linspace(12.0, 12.01, n),
                np.zeros(n), start_time_ns=None, source='test')
    # interval mean speeds 0 5 10 10 20 30 30 15 m/s = 0 18 36 36 72 108 108 54 km/h
    urban, rural, motorway = (driving_statistics([trip], road) for road in ('urban', 'rural', 'motorway'))
    assert urban['km'] == pytest.approx(0.040) and rural['km'] == pytest.approx(0.020)
    assert motorway['km'] == pytest.approx(0.060)
    assert urban['stops_per_km'] == pytest.approx(1 / 0.040)          # the stop at the end: urban
    assert rural['stops_per_km'] == 0.0 and motorway['rpa_mps2'] == 0.0
    assert urban['rpa_mps2'] == pytest.approx(5 * 10 / 40)             # sum v a+ dt / distance
    assert rural['rpa_mps2'] == pytest.approx(20 * 20 / 20)
    assert urban['idle_share'] == pytest.approx(2 / 5)                 # 2 of its 5 s at rest


def test_generator_matches_the_real_logs_per_road_class():
    """The calibration holds on routes it was not tuned on (fleet commuters of another seed):
    per road class, acceleration spread and RPA within 25 %, urban stops and idle within 35 %
    of the 16 real trips (data/motives)."""
    from phev_core.synthetic import driving_statistics
    from phev_fleet.commuters import make_commuter

    real = []
    for route_name in ('hilly_cd', 'hilly_dc', 'expressway_ab', 'expressway_ba'):
        scenario = load_scenario(BAGS / route_name / 'scenario.yaml')
        real += [read_trip_bag(bag) for bag in scenario.training + scenario.validation]
    routes = [load_route_description(ROUTE)] + [make_commuter(99, index).route for index in range(6)]
    synthetic = [synthetic_trip(route, 5, index, ('free', 'dense', 'queue')[index])[0]
                 for route in routes for index in range(2)]
    for road in ('urban', 'rural', 'motorway'):
        ours, theirs = driving_statistics(synthetic, road), driving_statistics(real, road)
        for key in ('accel_std_mps2', 'rpa_mps2'):
            assert ours[key] == pytest.approx(theirs[key], rel=0.25), (road, key)
    ours, theirs = driving_statistics(synthetic, 'urban'), driving_statistics(real, 'urban')
    for key in ('stops_per_km', 'idle_share'):
        assert ours[key] == pytest.approx(theirs[key], rel=0.35), key


def test_a_route_with_an_unknown_kind_of_road_is_named_in_one_line(tmp_path):
    text = ROUTE.read_text().replace('road: rural', 'road: gravel', 1)
    route = tmp_path / 'route.yaml'
    route.write_text(text)
    result = subprocess.run([str(SYNTH), '--route', str(route), '--out', str(tmp_path / 'out'), '--trips', '2'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert f"{route}: sections[2].road = 'gravel': expected one of urban, rural, motorway" in result.stderr
    assert not (tmp_path / 'out').exists()
