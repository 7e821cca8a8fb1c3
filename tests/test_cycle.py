"""The standard-cycle command through its executable: charge-depleting Wh/km against the
cycle's tractive energy computed here from the trace, the charge-sustaining J1711
correction, and its errors."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

CYCLE = Path(get_package_prefix('phev_bringup')) / 'lib' / 'phev_bringup' / 'cycle'
WLTC = Path(get_package_share_directory('phev_comparison')) / 'cycles' / 'wltc_class3b.csv'


def run(*args, timeout=300):
    return subprocess.run([str(CYCLE), *args], capture_output=True, text=True, timeout=timeout)


def trace(path):
    rows = [line.split(',') for line in path.read_text().splitlines() if line and not line.startswith(('#', 't'))]
    data = np.array(rows, float)
    return data[:, 0], data[:, 1] / 3.6


def test_wltc_is_the_regulatory_trace():
    time, speed = trace(WLTC)
    assert len(time) == 1801 and round(float(np.sum(speed * 3.6)), 1) == 83758.6     # GTR 15 checksum
    assert abs(float(np.sum(0.5 * (speed[1:] + speed[:-1]))) / 1000 - 23.266) < 0.005         # 23.266 km


@pytest.mark.parametrize('name, seconds, miles, top_mph', [('udds', 1369, 7.45, 56.7), ('hwfet', 765, 10.26, 59.9),
                                                           ('us06', 600, 8.01, 80.3)])
def test_epa_cycles_match_the_published_figures(name, seconds, miles, top_mph):
    """EPA's figures for its schedules (40 CFR 86 App. I, 600 App. I): duration, distance, top speed."""
    time, speed = trace(WLTC.parent / f'{name}.csv')
    assert time[-1] == seconds
    assert float(np.sum(0.5 * (speed[1:] + speed[:-1]))) / 1609.344 == pytest.approx(miles, abs=0.006)
    assert float(speed.max()) / 0.44704 == pytest.approx(top_mph, abs=1e-4)


def test_charge_depleting_consumption_follows_from_the_road_load():
    result = run('--cycle', 'wltc_class3b', '--mode', 'cd')
    assert result.returncode == 0, result.stderr
    wh_per_km = float(re.search(r'([0-9.]+) Wh/km at the battery terminals', result.stdout).group(1))
    # by hand, Table 1 road load on the trace: traction and braking energy at the wheels
    time, speed = trace(WLTC)
    mid, acceleration = 0.5 * (speed[1:] + speed[:-1]), np.diff(speed)
    force = 0.5 * 1.2 * 0.30 * 2.25 * mid ** 2 + np.where(mid > 0, 1720 * 9.81 * 0.008,
                                                          0) + (1720 + 4 / 0.09) * acceleration
    power = force * mid
    km = float(np.sum(mid)) / 1000
    traction, braking = np.sum(np.maximum(power, 0)) / 3600 / km, -np.sum(np.minimum(power, 0)) / 3600 / km
    aux = 200 * (2 - 0.95) * 1800 / 3600 / km
    # final drive 0.97, motor and inverter 0.85-0.95 each way; braking recovered at most that way
    low = traction / (0.97 * 0.95) - braking * 0.97 * 0.95 + aux
    high = traction / (0.97 * 0.85) - braking * 0.97 * 0.85 * 0.8 + aux      # the brakes may take some
    assert low < wh_per_km < high, (low, wh_per_km, high)
    assert 'engine starts 0' in result.stdout and 'shortfall 0.0 s' in result.stdout


def test_charge_sustaining_fuel_is_corrected_by_regression(tmp_path):
    time, speed = trace(WLTC)
    short = tmp_path / 'wltc_low_medium.csv'
    keep = time <= 1022                                           # the low and medium phases
    short.write_text('time_s,speed_kmh\n' + '\n'.join(f"{t:.0f},{v * 3.6:.1f}" for t,
                                                      v in zip(time[keep], speed[keep])))
    result = run('--file', str(short), '--mode', 'cs', timeout=600)
    assert result.returncode == 0, result.stderr
    runs = re.findall(r'CS from SoC ([0-9.]+): fuel ([0-9.]+) g, final SoC [0-9.]+, net battery energy ([-+0-9.]+) Wh',
                      result.stdout)
    assert [r[0] for r in runs] == ['0.28', '0.30', '0.32']
    fuel, energy = np.array([float(r[1]) for r in runs]), np.array([float(r[2]) for r in runs])
    corrected = float(re.search(r'SAE J1711\): ([0-9.]+) g = ([0-9.]+) l/100 km', result.stdout).group(1))
    slope, intercept = np.polyfit(energy, fuel, 1)
    assert abs(corrected - intercept) < 0.06                         # fuel at zero net battery energy
    assert slope < 0                                  # more charge drawn, less fuel burnt
    litres = float(re.search(r'= ([0-9.]+) l/100 km', result.stdout).group(1))
    assert 3.0 < litres < 9.0                        # a 1.9 l petrol parallel hybrid in city driving


def test_bad_cycles_are_named(tmp_path):
    unknown = run('--cycle', 'nope')
    assert unknown.returncode == 2 and \
        "cycle = 'nope': no such shipped cycle (shipped: hwfet, udds, us06, wltc_class3b)" \
        in unknown.stderr
    bad = tmp_path / 'bad.csv'
    bad.write_text('time_s,speed_kmh\n0,0\n1,abc\n')
    result = run('--file', str(bad))
    assert result.returncode == 2 and 'bad.csv: line 3' in result.stderr and 'Traceback' not in result.stderr


def test_the_vehicles_charge_sustaining_lambda_sustains_charge_over_wltc():
    """CDCS's price of charge (phev_ecms CHARGE_SUSTAINING_LAMBDA): the ECMS at that constant
    lambda ends WLTC class 3b within 0.002 of the SoC it started from (0.30), charge a bit
    dearer ends above, a bit cheaper below; the command finds the same lambda."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_comparison.cli.cycle import read_cycle
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_ecms.equivalence import CHARGE_SUSTAINING_LAMBDA, LawSettings
    from phev_ecms.oracle import ConstantLambdaLaw
    from phev_plant_sim.plant import PlantConfig, simulate

    assert LawSettings().lambda0 == CHARGE_SUSTAINING_LAMBDA
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    trip = read_cycle(WLTC)
    final = lambda lam: simulate(model.vehicle, trip, EcmsController(ECMS(model), ConstantLambdaLaw(lam)),
                                 PlantConfig(initial_soc=0.30)).final_soc
    assert abs(final(CHARGE_SUSTAINING_LAMBDA) - 0.30) <= 0.002
    assert final(CHARGE_SUSTAINING_LAMBDA - 0.5) > 0.30 > final(CHARGE_SUSTAINING_LAMBDA + 0.5)
    result = run('--cycle', 'wltc_class3b', '--mode', 'cs-lambda')
    assert result.returncode == 0, result.stderr
    found = float(re.search(r'charge-sustaining lambda from SoC 0\.30: (-?[\d.]+) EUR', result.stdout).group(1))
    # the final SoC is within the command's 0.0005 of 0.30 over a band of lambdas (-5.425 and
    # -5.413 both are: the search stops at the first it meets), so the same price to 0.02
    assert abs(final(found) - 0.30) <= 0.0005 and found == pytest.approx(CHARGE_SUSTAINING_LAMBDA, abs=0.02)
