"""cycle: the plant on a standard drive cycle, the figures a powertrain engineer checks first.

- ``--mode cd`` (charge depleting, electric only): from soc_max with the rule controller
  kept electric (the engine only where the motor alone cannot meet the demand, reported),
  the electric consumption at the battery terminals in Wh/km (net battery energy over
  distance, aux included), beside the cycle's tractive energy at the wheels from Eq. 1
  (the physics it must exceed on traction and may recover part of on braking).
- ``--mode cs`` (charge sustaining): the ECMS under the CDCS law at x_f from three start
  SoCs (x_f - 0.02, x_f, x_f + 0.02); fuel regressed on the net battery energy over the
  three runs and read at zero net energy (SAE J1711's SoC correction), in l/100 km.
- ``--mode cs-lambda``: the vehicle's charge-sustaining price of charge, the constant
  lambda with which the ECMS ends the cycle where it started, at x_f (found as the
  constant-lambda oracle finds lambda*, phev_ecms.oracle, to within 0.0005 of x_f): what
  CDCS sustains charge from (the ECMS's ``cdcs_lambda0``, phev_ecms.equivalence).

Both print the speed-trace error (RMS of the plant's speed against the cycle). Cycles are
CSV files of ``time_s,speed_kmh`` (shipped: ``cycles/`` of this package, with provenance),
or any such file with ``--file``. The command lives in phev_comparison, not phev_plant_sim:
its charge-sustaining runs need the ECMS, and the plant does not depend on the ECMS.
"""

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from phev_core.errors import InputError
from phev_core.quasi_static import FUEL_DENSITY_KG_PER_L, fit_quasi_static_model
from phev_core.trip import Trip
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.equivalence import LawSettings
from phev_plant_sim.plant import PlantConfig, simulate
from phev_plant_sim.rule_controller import RuleController
from phev_core.arguments import non_negative_float, real_number, soc_fraction

CS_SOC_OFFSETS = (-0.02, 0.0, 0.02)


def cycles_dir():
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('phev_comparison')) / 'cycles'


def read_cycle(path):
    """A cycle CSV as a flat Trip (speed in m/s); errors name the file, line and value."""
    path = Path(path)
    try:
        lines = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith('#')]
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, 'file', str(path), f"cannot read ({type(error).__name__})") from None
    rows = list(csv.reader(lines))
    if not rows or [c.strip() for c in rows[0][:2]] != ['time_s', 'speed_kmh']:
        raise InputError(path, 'header', rows[0] if rows else '', "expected the columns 'time_s,speed_kmh'")
    time, speed = [], []
    for number, row in enumerate(rows[1:], 2):
        try:
            t, v = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            raise InputError(path, f'line {number}', ','.join(row), 'expected two numbers') from None
        if not (math.isfinite(t) and math.isfinite(v)) or not 0.0 <= v <= 250.0:
            raise InputError(path, f'line {number}', v, 'speed_kmh must lie in [0, 250]')
        if time and t <= time[-1]:
            raise InputError(path, f'line {number}', t, 'time_s must increase')
        time.append(t)
        speed.append(v / 3.6)
    if len(time) < 2:
        raise InputError(path, 'rows', len(time), 'a cycle needs at least two samples')
    n = len(time)
    return Trip(path.stem, np.array(time), np.array(speed), np.full(n, 57.7), np.full(n, 11.97), np.full(n, 0.0),
                source=str(path))


def tractive_energy_wh(model, trip):
    """Positive and negative tractive energy at the wheels over the cycle [Wh], Eq. 1 on
    the 1 Hz trace (flat road)."""
    speed = trip.speed_mps
    mid = 0.5 * (speed[1:] + speed[:-1])
    dt = np.diff(trip.time_s)
    power = model.wheel_torque_demand(mid, np.diff(speed) / dt, 0.0) / model.vehicle.wheel_radius * mid
    return float(np.sum(np.maximum(power, 0) * dt)) / 3600.0, float(np.sum(np.minimum(power, 0) * dt)) / 3600.0


def charge_depleting(vehicle, trip):
    config = PlantConfig(initial_soc=vehicle.soc_max)
    result = simulate(vehicle, trip, RuleController(vehicle, charge_sustain_soc=0.0), config)
    km = result.distance_m / 1000.0
    return {'wh_per_km': result.electric_energy_j / 3600.0 / km, 'km': km, 'fuel_kg': result.fuel_kg,
            'soc_used': vehicle.soc_max - result.final_soc, 'speed_rms_kmh': result.speed_rms_error_mps * 3.6,
            'shortfall_s': result.shortfall_steps * config.dt, 'engine_starts': result.engine_starts}


def charge_sustaining(model, trip, final_soc, lambda0, kp, ki):
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_ecms.equivalence import CDCSLaw

    vehicle = model.vehicle
    runs = []
    for offset in CS_SOC_OFFSETS:
        controller = EcmsController(ECMS(model), CDCSLaw(final_soc, lambda0, kp, ki))
        result = simulate(vehicle, trip, controller, PlantConfig(initial_soc=final_soc + offset))
        runs.append({'initial_soc': final_soc + offset, 'final_soc': result.final_soc, 'fuel_kg': result.fuel_kg,
                     'net_battery_wh': result.electric_energy_j / 3600.0, 'km': result.distance_m / 1000.0,
                     'speed_rms_kmh': result.speed_rms_error_mps * 3.6})
    energy = np.array([r['net_battery_wh'] for r in runs])
    fuel = np.array([r['fuel_kg'] for r in runs])
    slope, intercept = np.polyfit(energy, fuel, 1)          # fuel = intercept + slope x net battery energy
    km = float(np.mean([r['km'] for r in runs]))
    return runs, {'fuel_kg_at_zero_net': float(intercept), 'kg_per_wh': float(slope),
                  'l_per_100km': float(intercept) / FUEL_DENSITY_KG_PER_L / km * 100.0, 'km': km}


CS_LAMBDA_TOLERANCE = 0.0005


def charge_sustaining_lambda(model, trip, final_soc):
    """The constant lambda with which the ECMS ends ``trip`` at the SoC it started from,
    ``final_soc``: the oracle's search from x_f to x_f (OracleResult)."""
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_ecms.oracle import constant_lambda_oracle

    config = PlantConfig(initial_soc=final_soc)
    return constant_lambda_oracle(
        lambda law: simulate(model.vehicle, trip, EcmsController(ECMS(model), law), config), final_soc, trip.name,
        tolerance=CS_LAMBDA_TOLERANCE)


def build_parser():
    parser = argparse.ArgumentParser(
        prog='cycle', description=__doc__.split('\n\n')[0] + ' Charge-depleting Wh/km or charge-sustaining, '
        'SoC-corrected l/100 km (SAE J1711 regression over three start SoCs).')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--cycle', help="a shipped cycle by name (see --list)")
    source.add_argument('--file', help='a cycle CSV with the columns time_s,speed_kmh')
    source.add_argument('--list', action='store_true', help='list the shipped cycles')
    parser.add_argument('--mode', choices=('cd', 'cs', 'cs-lambda'), default='cd',
                        help="charge depleting, charge sustaining, or the vehicle's charge-sustaining lambda")
    parser.add_argument('--vehicle', help="vehicle YAML (default: phev_core's Table 1 vehicle)")
    parser.add_argument('--final-soc', type=soc_fraction, default=0.30, help='x_f of the charge-sustaining runs')
    parser.add_argument('--lambda0', type=real_number(), default=LawSettings().lambda0,
                        help="CDCS's charge-sustaining lambda0, EUR per unit SoC (default: the vehicle's)")
    parser.add_argument('--kp', type=non_negative_float, default=600.0)
    parser.add_argument('--ki', type=non_negative_float, default=0.3)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        if args.list:
            for path in sorted(cycles_dir().glob('*.csv')):
                print(path.stem)
            return 0
        path = Path(args.file) if args.file else cycles_dir() / f"{args.cycle}.csv"
        if args.cycle and not path.is_file():
            known = ', '.join(sorted(p.stem for p in cycles_dir().glob('*.csv')))
            raise InputError('--cycle', 'cycle', args.cycle, f"no such shipped cycle (shipped: {known})")
        trip = read_cycle(path)
        vehicle = load_vehicle(args.vehicle or default_vehicle_path())
    except InputError as error:
        print(f"cycle: error: {error}", file=sys.stderr)
        return 2
    model = fit_quasi_static_model(vehicle)
    positive, negative = tractive_energy_wh(model, trip)
    km = float(np.sum(0.5 * (trip.speed_mps[1:] + trip.speed_mps[:-1]) * np.diff(trip.time_s))) / 1000.0
    print(f"cycle {trip.name}: {trip.duration_s:.0f} s, {km:.2f} km, mean {km / trip.duration_s * 3600:.1f} km/h; "
          f"vehicle {vehicle.name}")
    print(f"  tractive energy at the wheels (Eq. 1, flat): +{positive / km:.1f} Wh/km traction, "
          f"{negative / km:.1f} Wh/km braking")
    if args.mode == 'cd':
        r = charge_depleting(vehicle, trip)
        print(f"  charge depleting, electric only from SoC {vehicle.soc_max:.2f}: {r['wh_per_km']:.1f} Wh/km at the "
              f"battery terminals (aux included), SoC used {r['soc_used']:.3f}")
        print(f"  speed trace: RMS error {r['speed_rms_kmh']:.2f} km/h, shortfall {r['shortfall_s']:.1f} s; "
              f"engine starts {r['engine_starts']} (fuel {r['fuel_kg'] * 1e3:.1f} g: where the motor alone could not)")
        return 0
    if args.mode == 'cs-lambda':
        found = charge_sustaining_lambda(model, trip, args.final_soc)
        print(f"  charge-sustaining lambda from SoC {args.final_soc:.2f}: {found.lambda_star:.3f} EUR per unit SoC "
              f"(final SoC {found.final_soc:.4f}{'' if found.within_tolerance else ', NOT within '}"
              f"{'' if found.within_tolerance else CS_LAMBDA_TOLERANCE}; fuel {found.fuel_kg * 1e3:.1f} g, "
              f"{found.runs} runs)")
        return 0
    runs, fit = charge_sustaining(model, trip, args.final_soc, args.lambda0, args.kp, args.ki)
    for run in runs:
        print(f"  CS from SoC {run['initial_soc']:.2f}: fuel {run['fuel_kg'] * 1e3:.1f} g, final SoC "
              f"{run['final_soc']:.3f}, net battery energy {run['net_battery_wh']:+.1f} Wh, speed RMS "
              f"{run['speed_rms_kmh']:.2f} km/h")
    print(f"  SoC-corrected fuel (regression on net battery energy, SAE J1711): "
          f"{fit['fuel_kg_at_zero_net'] * 1e3:.1f} g "
          f"= {fit['l_per_100km']:.2f} l/100 km ({fit['kg_per_wh'] * 1e3:.3f} g of fuel per Wh of battery energy)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
