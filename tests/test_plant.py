"""The forward plant (phev_plant_sim.plant): energy balance, consumption, grade, driver
tracking on real trips, and physical limits under adversarial commands."""

import math
import random

import numpy as np
import pytest

from conftest import BAGS
from phev_core.components import Motor
from phev_core.trip import Trip
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_core.command import Command
from phev_plant_sim.plant import GRAVITY, Plant, PlantConfig, simulate
from phev_plant_sim.rule_controller import RuleController


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(default_vehicle_path())


def synthetic_trip(speed, altitude=None, dt=1.0, name='synthetic'):
    speed = np.asarray(speed, float)
    time = np.arange(len(speed)) * dt
    altitude = np.full(len(speed), 100.0) if altitude is None else np.asarray(altitude, float)
    return Trip(name, time, speed, np.full(len(speed), 57.7), np.full(len(speed), 11.97), altitude)


def segment(trip, start_s, end_s):
    keep = (trip.time_s >= start_s) & (trip.time_s <= end_s)
    return Trip(trip.name, trip.time_s[keep], trip.speed_mps[keep], trip.latitude_deg[keep],
                trip.longitude_deg[keep], trip.altitude_m[keep])


def test_energy_closes_on_a_real_trip_segment(vehicle):
    trip = segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_021'), 100, 400)
    result = simulate(vehicle, trip, RuleController(vehicle, charge_sustain_soc=0.45), PlantConfig(initial_soc=0.47))
    e = result.energy
    assert e.fuel_chemical > 0 and e.battery_chemical > 0      # both sources were used
    assert abs(e.supplied - e.accounted) <= 0.005 * e.supplied


def test_electric_consumption_at_constant_speed_follows_from_the_parameters(vehicle):
    v = 15.0
    trip = synthetic_trip(np.full(121, v))
    plant = Plant(vehicle, trip, PlantConfig(initial_soc=0.8))
    controller = RuleController(vehicle)
    energy_start, time_start = None, 30.0
    while not plant.finished:
        state = plant.observe()
        if state.time_s >= time_start and energy_start is None:
            energy_start = plant.electric_energy
        plant.step(controller(state))
    measured = (plant.electric_energy - energy_start) / (trip.duration_s - time_start)
    # steady state by hand from Table 1: road load 0.5 1.2 0.30 2.25 15^2 + 1720 9.81 0.008
    # = 91.1 + 135.0 = 226.1 N; at the motor shaft 226.1 N x 0.3 m / (0.97 x 4.4) = 15.9 N m at
    # 15 / 0.3 x 4.4 = 220 rad/s: 3.50 kW; aux 200 W x (2 - 0.95) = 210 W
    shaft_power, aux = 3496.0, 210.0
    # the motor at 3.5 % of its rated torque: a traction PMSM and inverter are 0.80-0.92
    # efficient there (MC_PM49's measured 19.6 N m column at 2500-3000 rpm: 0.88-0.91)
    assert shaft_power / 0.92 + aux < measured < shaft_power / 0.80 + aux
    assert 75 < measured / v / 3.6 < 95       # Wh/km at a steady 54 km/h


def test_a_climb_costs_the_climbing_energy(vehicle):
    n = 241
    speed = np.full(n, 15.0)
    flat = simulate(vehicle, synthetic_trip(speed), RuleController(vehicle), PlantConfig(initial_soc=0.8))
    dh = 30.0
    distance = np.arange(n) * 15.0
    altitude = 100.0 + np.clip((distance - 1000.0) / 1500.0, 0.0, 1.0) * dh   # 2 % over 1.5 km
    hill = simulate(vehicle, synthetic_trip(speed, altitude), RuleController(vehicle), PlantConfig(initial_soc=0.8))
    climb = vehicle.mass * GRAVITY * dh
    assert hill.energy.climbing_work == pytest.approx(climb, rel=0.01)
    extra = hill.electric_energy_j - flat.electric_energy_j
    # the battery pays the climb through the final drive and the motor: more than m g dh, not wildly more
    assert climb / 1.0 < extra < climb / (0.97 * 0.80)


@pytest.mark.parametrize('route, trip, start, end', [
    ('hilly_cd', 'trip_021', 0, 240),          # stops and hills
    ('expressway_ab', 'trip_026', 400, 640),   # motorway speeds
])
def test_driver_follows_real_trips(vehicle, route, trip, start, end):
    real = segment(read_trip_bag(BAGS / route / trip), start, end)
    result = simulate(vehicle, real, RuleController(vehicle), PlantConfig(initial_soc=0.6))
    assert result.speed_rms_error_mps * 3.6 < 1.0
    assert result.distance_m == pytest.approx(real.length_m, rel=0.01)


def test_limits_hold_under_adversarial_commands(vehicle):
    rng = random.Random(7)
    real = segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_021'), 0, 200)
    plant = Plant(vehicle, real, PlantConfig(initial_soc=vehicle.soc_min + 0.003))
    motor = Motor(vehicle, vehicle.motor_max_speed)
    choices = [float('nan'), float('inf'), -float('inf'), 1e6, -1e6, 0.0]
    standstill_s = 0.0
    faults = 0
    while not plant.finished:
        state = plant.observe()
        if rng.random() < 0.3:
            command = Command(rng.random() < 0.5, rng.choice(choices), rng.choice(choices))
        else:
            command = Command(rng.random() < 0.5, rng.uniform(-500, 500), rng.uniform(-3000, 3000))
        flags = plant.step(command)
        faults += bool(flags)
        after = plant.observe()
        assert all(math.isfinite(getattr(after, name)) for name in (
            'speed_mps', 'soc', 'battery_current_a', 'motor_torque_nm', 'engine_torque_nm', 'position_m'))
        assert vehicle.cell_current_min - 1e-9 <= after.battery_current_a <= vehicle.cell_current_max + 1e-9
        assert motor.min_torque(state.motor_speed_radps) - 1e-6 <= after.motor_torque_nm \
            <= motor.max_torque(state.motor_speed_radps) + 1e-6
        assert 0.0 <= after.engine_torque_nm <= plant.engine.max_torque(max(after.engine_speed_radps, 1e-3)) + 1e-6
        if after.speed_mps == 0.0:
            standstill_s += plant.config.dt
        # SoC: below soc_min only by the aux drain (the aux load is always supplied)
        aux_drain = vehicle.aux_power * 2 * (plant.k * plant.config.dt) / (vehicle.pack_energy_wh * 3600)
        assert vehicle.soc_min - aux_drain - 1e-6 <= after.soc <= vehicle.soc_max
    assert faults > 0.3 * plant.steps
    assert plant.fault_count >= faults


def test_invalid_command_holds_the_last_valid_one(vehicle):
    plant = Plant(vehicle, synthetic_trip(np.full(20, 10.0)), PlantConfig(initial_soc=0.6))
    plant.step(Command(False, 0.0, 50.0))
    flags = plant.step(Command(True, float('nan'), 10.0))
    assert flags & 1
    assert plant.observe().motor_torque_nm == pytest.approx(50.0) and not plant.engine_on


def test_a_trip_beyond_the_cars_power_is_followed_as_closely_as_limits_allow(vehicle):
    # 0 -> 40 m/s in 8 s (5 m/s^2): beyond 65 kW + 66 kW for this 1.7 t car
    speed = np.concatenate((np.zeros(3), np.linspace(0, 40, 9), np.full(10, 40.0)))
    result = simulate(vehicle, synthetic_trip(speed), RuleController(vehicle), PlantConfig(initial_soc=0.8))
    assert result.shortfall_steps > 300
    assert result.speed_rms_error_mps > 2.0
    assert result.distance_m < synthetic_trip(speed).length_m


@pytest.mark.parametrize('route, trip', [('hilly_cd', 'trip_024'), ('expressway_ab', 'trip_029')])
def test_validation_trips_exceed_the_electric_range_of_their_scenario(vehicle, route, trip):
    from phev_core.scenario import load_scenario

    scenario = load_scenario(BAGS / route / 'scenario.yaml')
    real = read_trip_bag(BAGS / route / trip)
    config = PlantConfig(initial_soc=scenario.initial_soc)
    result = simulate(vehicle, real, RuleController(vehicle, charge_sustain_soc=scenario.final_soc),
                      config, trace_every=100)
    soc = np.array(result.trace['soc'])
    position = np.array(result.trace['position_m'])
    depleted_at = position[np.argmax(soc <= scenario.final_soc)]
    assert soc.min() <= scenario.final_soc             # the battery reaches x_f before the end
    assert 0.2 < depleted_at / result.distance_m < 0.8  # electric range: a fair part of the trip


def test_the_soc_floor_holds_while_moving_under_engine_only_commands(vehicle):
    """At soc_min the motor may not discharge: engine-only driving at 25 m/s for 300 s
    costs the battery the auxiliary load and nothing else (the motor's spin loss must not
    come from the battery)."""
    trip = synthetic_trip(np.full(301, 25.0))
    plant = Plant(vehicle, trip, PlantConfig(initial_soc=vehicle.soc_min))
    gains = [r * e * vehicle.final_drive_ratio * vehicle.final_drive_efficiency
             for r, e in zip(vehicle.gear_ratios, vehicle.gear_efficiencies)]
    while not plant.finished:
        state = plant.observe()
        engine = max(state.wheel_torque_demand_nm, 0.0) / gains[state.gear - 1]
        plant.step(Command(True, engine, 0.0))
    duration = plant.k * plant.config.dt
    # aux drain by hand: P_aux (2 - eta) through the cells at their OCV near soc_min, Q = 37 Ah
    cells_ocv = vehicle.cells_in_series * plant.battery.ocv(vehicle.soc_min)
    aux_drain = (vehicle.aux_power * (2.0 - vehicle.converter_efficiency) * duration / cells_ocv
                 / vehicle.cell_capacity_c)
    assert plant.soc >= vehicle.soc_min - aux_drain * 1.01
    assert plant.soc <= vehicle.soc_min                      # the drain is there: the aux load is supplied
    assert plant.position > 0.99 * 25.0 * duration            # and the car kept its speed
