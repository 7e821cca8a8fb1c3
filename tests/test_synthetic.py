"""Synthetic Gothenburg-scale commute (phev_core.synthetic, synth_trips): SYNTHETIC data."""

import subprocess
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

from conftest import BAGS
from phev_core.scenario import load_scenario
from phev_core.synthetic import ACCELERATION_LIMIT, DECELERATION_LIMIT, DRIVER_FACTOR, NOISE_LIMIT, \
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
    assert custom['synthetic'] == 'true' and custom['generator.seed'] == '7' and custom['generator.version'] == '2'
    assert 'SYNTHETIC' in custom['source']


@pytest.mark.parametrize('departure', ['free', 'dense', 'queue'])
def test_physical_plausibility(departure):
    route = load_route_description(ROUTE)
    trip, meta = synthetic_trip(route, 11, 3, departure)
    v = trip.speed_mps
    a = np.diff(v) / np.diff(trip.time_s)
    v_mid = 0.5 * (v[1:] + v[:-1])
    # 1 Hz means of a 10 Hz drive: within the generator's limits, which fall with speed
    assert np.all(a <= ACCELERATION_LIMIT[0] * (1 - np.minimum(v[:-1], v[1:]) / ACCELERATION_LIMIT[1]) + 0.05)
    assert np.all(a >= -DECELERATION_LIMIT[0] * (1 - np.minimum(v[:-1], v[1:]) / DECELERATION_LIMIT[1]) - 0.05)
    limits = np.array([route.limit_at(z) for z in trip.distance_m])
    assert np.all(v <= limits * DRIVER_FACTOR[3] + NOISE_LIMIT + 1e-6)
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
