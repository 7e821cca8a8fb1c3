"""The quasi-static model (Sec. 2): Eqs. 1-11 and 16, fitted to the plant's maps."""

import subprocess

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix

from phev_core.quasi_static import GRAVITY, component_models, fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle(default_vehicle_path())


@pytest.fixture(scope='module')
def model(vehicle):
    return fit_quasi_static_model(vehicle)


def test_wheel_torque_demand_is_eq1(vehicle, model):
    v, a, theta = 20.0, 0.5, 0.03
    force = (0.5 * 1.2 * 0.30 * 2.25 * v ** 2 + 1720 * GRAVITY * (0.008 * np.cos(theta) + np.sin(theta))
             + (1720 + 4 / 0.3 ** 2) * a)
    assert model.wheel_torque_demand(v, a, theta) == pytest.approx(0.3 * force)
    assert model.wheel_torque_demand([0, v], [0, a], [0, theta]).shape == (2,)


def test_torque_balance_eq2_with_sign_dependent_final_drive(model):
    for demand in (800.0, -600.0):
        engine_torque, gear = 40.0, 3
        motor_torque = model.motor_torque_for(demand, engine_torque, gear)
        eta_f = 0.97 if demand >= 0 else 1 / 0.97
        eta_gb, r_gb = 0.88 + 0.02 * gear, [2.6, 1.6, 1.0, 0.7, 0.5][gear - 1]
        assert eta_f * 4.4 * (motor_torque + eta_gb * r_gb * engine_torque) == pytest.approx(demand)


def test_fits_are_close_to_the_maps(vehicle, model):
    r = model.report
    assert r.fuel_rms_relative < 0.06           # affine fuel per speed: a few % of the mean rate
    assert r.motor_rms_w < 300 and r.motor_max_w < 1500
    assert r.ocv_rms_v < 0.015 and r.ocv_max_v < 0.04
    engine, motor, battery = component_models(vehicle)
    # spot checks against the maps themselves
    assert model.fuel_rate(300.0, 80.0) == pytest.approx(engine.fuel_rate(300.0, 80.0), rel=0.08)
    assert model.motor_power(250.0, 150.0) == pytest.approx(motor.electric_power(250.0, 150.0), rel=0.03)
    assert model.open_circuit_voltage(0.5) == pytest.approx(battery.ocv(0.5), abs=0.03)
    assert model.a0 > 0 and np.all(model.b0 <= 0)   # OCV rises with SoC; Eq. 16 concave


def test_battery_equations_8_to_11(vehicle, model):
    soc, motor_power = 0.6, np.array([-30e3, 0.0, 20e3, 60e3])
    power = model.battery_power(motor_power)
    assert power - motor_power == pytest.approx(np.full(4, 200.0 * (2 - 0.95)))      # Eq. 9
    current = model.cell_current(power, soc)
    ocv = model.open_circuit_voltage(soc)
    assert 60 * (ocv * current - 2.1e-3 * current ** 2) == pytest.approx(power)       # Eq. 10
    assert model.soc_rate(power, soc) == pytest.approx(-current / (37 * 3600))         # Eq. 11
    low, high = model.battery_power_limits(soc)
    assert model.cell_current(high, soc) == pytest.approx(415.0)
    assert model.cell_current(low, soc) == pytest.approx(-320.0)
    assert np.isnan(model.cell_current(1e9, soc))


def test_simplified_model_tracks_the_simple_model(vehicle, model):
    speed, torque = 200.0, np.linspace(-150, 200, 8)
    soc_mid = 0.5 * (vehicle.soc_min + vehicle.soc_max)
    exact = model.soc_rate(model.battery_power(model.motor_power(speed, torque)), soc_mid)
    # quadratic vs the square root of Eq. 10, fitted over the motor's whole range at this
    # speed (-284..458 N m): within 4 % of the largest rate over the range
    assert model.simplified_soc_rate(speed, torque) == pytest.approx(exact, abs=0.04 * np.abs(exact).max())


def test_scalar_path_matches_the_vectorised_one(model):
    """The compiled ECMS's evaluation of the model (its data built by ScalarModel) against
    the model's numpy path."""
    from phev_core.compiled import cell_current, table1
    from phev_ecms import ecms_core

    data = ecms_core.ecms_data(model, 0.01, 2.0)
    for w, t in ((60.0, 30.0), (333.0, 120.0)):
        assert ecms_core.fuel_rate_and_slope(data, w, t)[0] == pytest.approx(float(model.fuel_rate(w, t)), rel=1e-12)
        d0, d1, d2, d3 = (table1(data, int(data[slot]), w)
                          for slot in (ecms_core.E_D0, ecms_core.E_D1, ecms_core.E_D2, ecms_core.E_D3))
        for torque in (t, -t):
            assert (d0 * torque + d1) * torque + d2 + d3 * abs(torque) == pytest.approx(
                float(model.motor_power(w, torque)), rel=1e-12)
    power, v = 25e3, model.vehicle
    current = cell_current(model.a0 * 0.5 + model.a1, power, v.cells_in_series, v.cell_resistance)
    assert -current / v.cell_capacity_c == pytest.approx(float(model.soc_rate(power, 0.5)), rel=1e-12)


def test_model_fit_command_prints_errors_and_draws_the_figure(tmp_path):
    exe = f"{get_package_prefix('phev_core')}/lib/phev_core/model_fit"
    png = tmp_path / 'fit.png'
    result = subprocess.run([exe, '--plot', str(png)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'engine fuel rate, convex piecewise affine per speed' in result.stdout and 'rms' in result.stdout
    assert 'spin loss with the inverter idle' in result.stdout and 'engine restart' in result.stdout
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000
    bad = subprocess.run([exe, '--vehicle', str(tmp_path / 'none.yaml')], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'none.yaml: file' in bad.stderr and 'Traceback' not in bad.stderr


def test_the_conduction_term_removes_the_light_load_offset(vehicle, model):
    """At 0 rad/s the completed loss map is the loss model's k3 |T| + k4 T^2 (the 0 rpm row
    has no measured cell): the fit's d3 and d0 there are k3 and k4 (phev_core.components,
    fitted to the map's measured cells), and the power at zero torque is ~0, where a single
    parabola through |T| over -T_max..T_max sits 3/16 k3 T_max above it (Eq. 3 as printed)."""
    _, motor, _ = component_models(vehicle)
    k = dict(zip(('k0', 'k1', 'k2', 'k3', 'k4', 'k5'), motor.loss_model.coefficients))
    assert model.d3[0] == pytest.approx(k['k3'], rel=0.05) and model.d0[0] == pytest.approx(k['k4'], rel=0.1)
    assert abs(float(model.motor_power(0.0, 0.0))) < 50.0
    paper = fit_quasi_static_model(vehicle, conduction_term=False)
    t_max = float(vehicle.motor_max_torque.y.max())
    assert np.all(paper.d3 == 0.0) and np.all(paper.b3 == 0.0)
    assert float(paper.motor_power(0.0, 0.0)) == pytest.approx(3 / 16 * k['k3'] * t_max, rel=0.25)
    # convex in T at every speed (the programs take it as an epigraph): d0 >= 0, d3 >= 0
    assert np.all(model.d0 >= 0.0) and np.all(model.d3 >= 0.0) and np.all(model.b0 <= 0.0) and np.all(model.b3 <= 0.0)
    # the torque at a power inverts the power on both branches (where P rises with T: at a
    # standstill motoring and generating cost the same loss, so only the motoring root counts)
    for w, torque in ((0.0, 40.0), (60.0, -40.0), (120.0, 35.0), (300.0, -120.0)):
        coefficients = model.motor_coefficients(w)
        assert float(model.motor_torque_at_power(*coefficients, model.motor_power(w, torque))) == pytest.approx(
            torque, abs=1e-6)


def test_a_stop_returns_the_braking_energy_less_the_motors_and_cells_losses(vehicle, model):
    """stop_recovery_soc against an energy balance by hand: braking from 15 m/s at 1 m/s^2
    (15 s, 112.5 m), the wheels get the kinetic energy less the rolling and drag work; the
    cells store at most that through the final drive, and the motor and cells lose some."""
    v0, a = 15.0, 1.0
    kinetic = 0.5 * (1720 + 4 / 0.3 ** 2) * v0 ** 2
    rolling = 1720 * GRAVITY * 0.008 * v0 ** 2 / (2 * a)
    drag = 0.5 * 1.2 * 0.30 * 2.25 * v0 ** 4 / (4 * a)              # integral of v^2 ds, v = v0 - a t
    at_motor = (kinetic - rolling - drag) * vehicle.final_drive_efficiency
    stored_soc = at_motor / (vehicle.cells_in_series * model.open_circuit_voltage(0.3) * vehicle.cell_capacity_c)
    recovered = model.stop_recovery_soc([v0], deceleration=a)[0]
    assert 0.7 * stored_soc < recovered < stored_soc, (recovered, stored_soc)
    speeds, table = model.stop_recovery_table()
    assert table[0] == 0.0 and np.all(np.diff(table[5:]) > 0)       # more speed, more charge back
    assert np.interp(v0, speeds, table) == pytest.approx(recovered, rel=1e-9)
