"""The hindsight bound made reachable (phev_plant_sim.replay, phev_comparison.yardsticks) and
the plant's loss ledger: a hand-built decision sequence replayed at 100 Hz burns the fuel
the engine map gives for it, the ledger balances and splits the fuel by what the engine
did, and on a real trip the bound's own decisions replayed land within 2 % of its fuel."""

import numpy as np
import pytest

from conftest import BAGS
from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc
from phev_core.components import Engine
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.trip import Trip, trip_segment
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_plant_sim.plant import (FUEL_LHV_J_PER_KG, GRAVITY, LEDGER_KEY, EnergyLedger, PlantConfig, ledger_from_text,
                                  ledger_text, simulate)
from phev_plant_sim.replay import ReplayController, gear_schedule

SPEED = 20.0          # m/s, constant: the gear and the road load are known by hand
SECONDS = 60


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(default_vehicle_path())


def constant_speed_trip(speed=SPEED, seconds=SECONDS):
    time = np.arange(seconds + 1, dtype=float)
    n = time.size
    return Trip('constant', time, np.full(n, speed), np.full(n, 57.7), np.full(n, 11.97), np.full(n, 100.0))


def plant_gear(vehicle, speed, config=PlantConfig()):
    """The shift schedule's gear at a steady speed, by hand: the highest gear whose engine
    speed stays above the downshift speed (upshifts happen above the upshift speed)."""
    motor_speed = speed / vehicle.wheel_radius * vehicle.final_drive_ratio
    gear = 1
    while gear < vehicle.gear_count and motor_speed * vehicle.gear_ratios[gear - 1] > config.upshift_speed:
        gear += 1
    return gear, motor_speed * vehicle.gear_ratios[gear - 1]


def test_a_hand_built_decision_sequence_burns_what_the_engine_map_gives(vehicle):
    """Engine off for 20 s, on at 60 N m for 30 s, off again: the replay burns one restart and
    30 s of the fuel map at (the gear's engine speed, 60 N m), the motor meeting the rest."""
    trip = constant_speed_trip()
    on = np.zeros(SECONDS, int)
    on[20:50] = 1
    torque = np.where(on > 0, 60.0, 0.0)
    controller = ReplayController(vehicle, on, torque, np.zeros(SECONDS, int))
    result = simulate(vehicle, trip, controller, PlantConfig(initial_soc=0.6), trace_every=1)
    gear, engine_speed = plant_gear(vehicle, SPEED)
    assert set(result.trace['gear'][1000:]) == {gear}
    assert gear_schedule(vehicle, trip)[10:].tolist() == [gear] * (SECONDS - 10)
    engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
    # the map's own value at the operating point, and the restart's fuel (phev_core.components)
    expected = 30.0 * engine.fuel_map(engine_speed, 60.0) + engine.start_fuel_kg
    assert result.engine_starts == 1
    # the lag: the torque rises over ~0.1 s from the first command, sent one lag early
    assert result.fuel_kg == pytest.approx(expected, rel=0.01)
    # the ledger: every restart's fuel in fuel_starts, the rest moving with the battery
    # discharging or charging as the motor meets the remainder of the road load
    e = result.energy
    assert e.fuel_starts == pytest.approx(engine.start_fuel_kg * FUEL_LHV_J_PER_KG, rel=1e-9)
    modes = e.fuel_standstill + e.fuel_charging + e.fuel_engine_only + e.fuel_assist + e.fuel_starts
    assert modes == pytest.approx(e.fuel_chemical, rel=1e-9)
    assert e.fuel_standstill == 0.0
    # 60 N m in this gear is more than the road load: the engine charges the battery
    road_load = 0.5 * vehicle.air_density * vehicle.drag_coefficient * vehicle.frontal_area * SPEED ** 2 \
        + vehicle.mass * GRAVITY * vehicle.rolling_resistance
    engine_at_wheel = 60.0 * vehicle.gear_ratios[gear - 1] * vehicle.gear_efficiencies[gear - 1] \
        * vehicle.final_drive_ratio * vehicle.final_drive_efficiency / vehicle.wheel_radius
    assert engine_at_wheel > road_load
    assert e.fuel_charging > 0.99 * (e.fuel_chemical - e.fuel_starts)
    # mean efficiency while on: 60 N m x engine speed over the map's fuel power
    assert e.engine_efficiency == pytest.approx(60.0 * engine_speed / (engine.fuel_map(engine_speed, 60.0)
                                                                       * FUEL_LHV_J_PER_KG), rel=0.01)


def test_the_ledger_balances_on_a_constant_speed_segment_by_hand(vehicle):
    """Engine alone (inverter idle) at 20 m/s on the flat: supplied = accounted within
    0.1 %, the aero and rolling work are the road load formula times the distance, and
    all the fuel is engine-only."""
    trip = constant_speed_trip()
    stages = SECONDS
    controller = ReplayController(vehicle, np.ones(stages, int), np.zeros(stages), np.ones(stages, int))
    result = simulate(vehicle, trip, controller, PlantConfig(initial_soc=0.6))
    e = result.energy
    assert abs(e.supplied - e.accounted) <= 0.001 * e.supplied
    distance = result.distance_m
    aero = 0.5 * vehicle.air_density * vehicle.drag_coefficient * vehicle.frontal_area * SPEED ** 2 * distance
    rolling = vehicle.mass * GRAVITY * vehicle.rolling_resistance * distance
    assert e.aero_loss == pytest.approx(aero, rel=0.005)
    assert e.rolling_loss == pytest.approx(rolling, rel=0.005)
    assert e.fuel_engine_only == pytest.approx(e.fuel_chemical - e.fuel_starts, rel=1e-9)
    assert e.motor_loss > 0.0 and e.brake_dissipation == pytest.approx(0.0, abs=1.0)
    # the ledger survives the bag's custom data as the report reads it
    read = ledger_from_text(ledger_text(e))
    assert all(abs(getattr(read, name) - value) <= 1e-3 for name, value in vars(e).items())
    with pytest.raises(ValueError, match='not an energy ledger'):
        ledger_from_text('[1, 2]')
    assert LEDGER_KEY.startswith('phev.')


def test_the_bound_replayed_in_the_plant_lands_within_2_percent_and_stays_above_it():
    """hilly_cd trip_024, its first 8 minutes from x0 0.34 to x_f 0.30: the bound on the
    plant's gear schedule, its decisions driven through the plant; both charge-balanced
    to x_f. The replay is within 2 % of the bound's fuel and no lower than it (0.5 %
    slack: the bound's 1e-4 SoC grid)."""
    from phev_comparison.yardsticks import plant_bound, replay_bound

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 480.0)
    config = PlantConfig(initial_soc=0.34)
    bound = plant_bound(model, trip, 0.34, 0.30, config)
    assert bound.gears == 'plant schedule' and len(bound.engine_on) == bound.stages
    replay = replay_bound(model.vehicle, trip, bound, config)
    kg = kg_per_unit_soc(-5.3)
    at_xf = lambda fuel, soc: fuel_at_target(fuel, soc, 0.30, kg)
    bound_fuel, replay_fuel = at_xf(bound.fuel_kg, bound.final_soc), at_xf(replay['fuel_kg'], replay['final_soc'])
    assert bound_fuel > 0.02 and replay['engine_starts'] == bound.engine_starts
    assert bound_fuel <= 1.005 * replay_fuel
    assert replay_fuel <= 1.02 * bound_fuel, (replay_fuel, bound_fuel)
    ledger = EnergyLedger(**replay['energy'])
    assert abs(ledger.supplied - ledger.accounted) <= 0.001 * ledger.supplied
