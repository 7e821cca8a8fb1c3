"""Component models against independent figures: the motor's measured source cells and
the targets of current traction PMSMs, the engine's convex fuel fit against the raw map,
the restart fuel against its cited figure, the idle inverter's drag."""

import math

import numpy as np
import pytest

from phev_core.command import Command
from phev_core.components import Engine, Motor
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, fit_quasi_static_model
from phev_core.trip import Trip
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.ecms import ECMS
from phev_plant_sim.plant import Plant, PlantConfig


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(default_vehicle_path())


@pytest.fixture(scope='module')
def motor(vehicle):
    return Motor(vehicle, vehicle.motor_max_speed)


@pytest.fixture(scope='module')
def model(vehicle):
    return fit_quasi_static_model(vehicle)


def steady_trip(speed, seconds):
    n = int(seconds) + 1
    return Trip('steady', np.arange(n, dtype=float), np.full(n, speed), np.full(n, 57.7), np.full(n, 11.97),
                np.full(n, 100.0))


# MC_PM49 source cells (unscaled) by hand to the Table 1 motor: speed x 130/157.08,
# torque x 458/274.4; motoring P_el = P_mech / eta, generating P_el = eta P_mech.
@pytest.mark.parametrize('speed, torque, eta', [
    (314.1593, 98.0, 0.9229),      # 3000 rpm, motoring
    (314.1593, -98.0, 0.9260),     # 3000 rpm, generating (measured, not mirrored)
    (104.7198, 156.8, 0.8403),     # 1000 rpm, motoring near the corner
    (523.5988, 39.2, 0.9300),      # 5000 rpm, light load
])
def test_motor_keeps_the_measured_source_cells(motor, speed, torque, eta):
    w, t = speed * 130.0 / 157.0796, torque * 458.0 / 274.4
    mechanical = w * t
    expected = mechanical / eta if t > 0 else mechanical * eta
    assert motor.electric_power(w, t) == pytest.approx(expected, rel=1e-3)


def test_motor_meets_the_efficiency_targets_of_a_current_traction_pmsm(vehicle, motor):
    rated = 458.0
    speeds = np.linspace(2000, 6000, 21) * math.pi / 30
    light = motor.efficiency_many(speeds[:, None], np.linspace(0.10, 0.25, 7)[None, :] * rated)
    assert light.min() >= 0.85
    speed = np.linspace(20.0, 700.0, 100)
    torque = np.linspace(5.0, rated, 100)
    eta = motor.efficiency_many(speed[:, None], torque[None, :])
    inside = torque[None, :] <= np.array([motor.max_torque(w) for w in speed])[:, None]
    assert np.nanmax(np.where(inside, eta, np.nan)) >= 0.93
    # the peak power of Table 1 (70 kW) within 5 %
    assert max(motor.max_torque(w) * w for w in speed) == pytest.approx(70e3, rel=0.05)


def test_motor_spin_loss_is_hundreds_of_watts_and_physical(motor):
    assert 100.0 < motor.loss_model.spin_loss(400.0) < 1000.0
    assert all(c >= 0.0 for c in motor.loss_model.coefficients)       # no loss term is a gain
    assert motor.spin_drag_torque(0.0) == 0.0
    # at zero torque the active inverter costs at least the spin loss (plus its own)
    for w in (100.0, 300.0, 600.0):
        assert motor.electric_power(w, 0.0) >= motor.loss_model.spin_loss(w) - 1e-9


def test_a_zero_torque_command_idles_the_inverter_and_drags_the_shaft(vehicle, motor):
    """Coasting at 20 m/s on the motor alone with 0 N m commanded: the battery gives the
    aux load only, the motor's loss in the ledger is its spin loss."""
    plant = Plant(vehicle, steady_trip(20.0, 5), PlantConfig(initial_soc=0.6))
    energy_before, loss_before = plant.electric_energy, plant.ledger.motor_loss
    seconds = 0.0
    while seconds < 2.0:
        plant.observe()
        speed = plant.speed / vehicle.wheel_radius * vehicle.final_drive_ratio
        plant.step(Command(False, 0.0, 0.0))
        seconds += plant.config.dt
        spin = motor.loss_model.spin_loss(speed)
        assert plant.last['power'] == pytest.approx(vehicle.aux_power * (2 - vehicle.converter_efficiency), rel=1e-9)
    drained = plant.electric_energy - energy_before
    assert drained == pytest.approx(210.0 * seconds, rel=1e-6)
    assert plant.ledger.motor_loss - loss_before == pytest.approx(spin * seconds, rel=0.05)


def test_engine_fuel_fit_holds_the_raw_map_where_it_is_convex(vehicle, model):
    """Against the scaled source map as read (no plant completion): every map point within
    full load that lies on the row's convex envelope is held within 3 %, full load included
    (where Eq. 4's single affine piece was 11 % low); every row is convex in torque."""
    fuel = vehicle.engine_fuel_rate
    engine = Engine(vehicle, vehicle.engine_idle_speed, 0.1)
    checked = 0
    for speed, row in zip(fuel.speed, fuel.values):
        limit = engine.max_torque(speed)
        if speed < vehicle.engine_idle_speed:
            continue                             # the engine never runs below idle
        inside = fuel.torque <= limit + 1e-9
        # the map's points within full load, with its idle completion at 0 N m (the map has
        # no 0 N m column; the plant extrapolates it), for the convexity test only
        torque = np.concatenate(([0.0], fuel.torque[inside]))
        values = np.concatenate(([engine.fuel_rate(speed, 0.0)], row[inside]))
        fitted = model.fuel_rate(speed, torque)
        for j in range(1, len(torque)):
            chords = [(torque[a], values[a], torque[b], values[b]) for a in range(j) for b in range(j + 1, len(torque))]
            convex = all(values[j] <= va + (vb - va) * (torque[j] - ta) / (tb - ta) + 1e-15
                         for ta, va, tb, vb in chords)
            if convex:
                assert fitted[j] == pytest.approx(values[j], rel=0.03), (speed, torque[j])
                checked += 1
        slopes = np.diff(model.fuel_rate(speed, np.linspace(0, limit, 60))) / (limit / 59)
        assert np.all(np.diff(slopes) >= -1e-12)
    assert checked >= 40
    # full load at the speed of maximum power: the map's BSFC there (FC_SI95 scaled)
    w = 520.0
    limit = engine.max_torque(w)
    assert model.fuel_rate(w, limit) == pytest.approx(engine.fuel_rate(w, limit), rel=0.03)


def test_a_restart_costs_ten_seconds_of_idling_in_the_plant_and_the_ecms(vehicle, model):
    engine = Engine(vehicle, vehicle.engine_idle_speed, 0.1)
    idle_rate = engine.fuel_rate(vehicle.engine_idle_speed, 0.0)
    plant = Plant(vehicle, steady_trip(0.0, 5), PlantConfig(initial_soc=0.6))
    for _ in range(100):                       # 1 s engine on at standstill, one start
        plant.observe()
        plant.step(Command(True, 0.0, 0.0))
    assert plant.engine_starts == 1
    # Gaines, Rask, Keller (Argonne, TRB 2013): a warm restart ~ 10 s of idling
    assert plant.fuel_used == pytest.approx(idle_rate * (10.0 + 1.0), rel=1e-6)
    assert 0.5e-3 < engine.start_fuel_kg < 3e-3          # grams for a 1.9 l engine, warm
    assert ECMS(model).start_penalty == pytest.approx(engine.start_fuel_kg * 1.75 / 0.745, rel=1e-12)
    assert FUEL_PRICE_EUR_PER_KG == pytest.approx(1.75 / 0.745)


def test_a_motoring_only_map_is_mirrored_and_completed(tmp_path):
    """MC_PM58 (motoring quadrant only, 0.30 placeholders): the generating losses mirror the
    motoring ones, and the placeholder cells take the loss model, not the 0.30 efficiency."""
    from phev_core.vehicle import MAPS_DIR

    text = default_vehicle_path().read_text()
    text = text.replace('motor_MC_PM49_eff_map.csv', 'motor_MC_PM58_eff_map.csv').replace(
        'motor_MC_PM49_max_torque.csv', 'motor_MC_PM58_max_torque.csv')
    path = tmp_path / 'pm58.yaml'
    path.write_text(text)
    vehicle = load_vehicle(path, maps_dir=MAPS_DIR)
    motor = Motor(vehicle, vehicle.motor_max_speed)
    w = 209.4395 * 130.0 / 130.8997                    # the 2000 rpm row, scaled to the 130 rad/s base speed
    for t in (25.0, 100.0, 200.0):
        torque = t * 458.0 / 400.0
        motoring = motor.electric_power(w, torque) - w * torque
        generating = motor.electric_power(w, -torque) + w * torque
        assert generating == pytest.approx(motoring, rel=1e-9)          # mirrored losses
    # the 0 N m column is a 0.30 placeholder in the source: the loss model fills it, and a loss
    # cannot fall as the torque rises, so it lies between 0 and the first measured column's loss
    # (25 N m at 2000 rpm: eta = 0.75 in the source)
    first = w * 25.0 * 458.0 / 400.0 * (1 / 0.75 - 1)
    assert 0.0 < motor.electric_power(w, 0.0) <= first
    assert all(c >= 0.0 for c in motor.loss_model.coefficients)
