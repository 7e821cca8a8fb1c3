"""Record the plant's and the ECMS's whole-trip results on every shipped validation trip,
for the equivalence test of the compiled core (tests/test_compiled_core.py).

    python tools/reference_results.py [--out tests/data/plant_reference_results.json]

Two closed loops per trip, both from the scenario's initial SoC: the rule controller
(charge sustaining at the scenario's final SoC) and the ECMS with the CDCS law (depleting,
then sustaining at x_f, so the split runs both ways and the 0.5 Hz decision switches).
The file names the commit it was computed at; it was first written by the pure-Python
plant and ECMS (before the numba core), so the test compares two implementations.
"""

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / 'tests' / 'data' / 'plant_reference_results.json'
FIGURES = ('fuel_kg', 'ah_throughput', 'final_soc', 'distance_m', 'electric_energy_j', 'speed_rms_error_mps',
           'engine_starts', 'shortfall_steps', 'fault_steps', 'fault_count')
CDCS_SETTINGS = dict(lambda0=-4.6, kp=600.0, ki=0.3)


def closed_loops(vehicle, model, scenario):
    """(name, controller factory) of the recorded loops for one scenario."""
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_ecms.equivalence import CDCSLaw
    from phev_plant_sim.rule_controller import RuleController
    return (('rule', lambda: RuleController(vehicle, charge_sustain_soc=scenario.final_soc)),
            ('ecms_cdcs', lambda: EcmsController(ECMS(model), CDCSLaw(scenario.final_soc, **CDCS_SETTINGS))))


def figures(result):
    values = {name: getattr(result, name) for name in FIGURES}
    values['energy'] = dataclasses.asdict(result.energy)
    return values


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT, help='JSON file to write (default: %(default)s)')
    args = parser.parse_args(argv)
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.scenario import find_scenarios, load_scenario
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig, simulate

    vehicle = load_vehicle(default_vehicle_path())
    model = fit_quasi_static_model(vehicle, conduction_term=False)   # the model the reference was recorded with
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    runs = []
    for path in find_scenarios(ROOT / 'bags'):
        scenario = load_scenario(path)
        for bag in scenario.validation:
            trip = read_trip_bag(bag)
            for name, make in closed_loops(vehicle, model, scenario):
                start = time.perf_counter()
                result = simulate(vehicle, trip, make(), PlantConfig(initial_soc=scenario.initial_soc))
                runs.append(dict(route=scenario.route_id, trip=bag.name, loop=name,
                                 initial_soc=scenario.initial_soc, final_soc_target=scenario.final_soc,
                                 **figures(result)))
                print(f"{scenario.route_id}/{bag.name} {name}: fuel {result.fuel_kg:.4f} kg, "
                      f"SoC {result.final_soc:.4f} ({time.perf_counter() - start:.1f} s)", flush=True)
    args.out.write_text(json.dumps(dict(commit=commit, date=time.strftime('%Y-%m-%d'),
                                        command='python tools/reference_results.py',
                                        cdcs_settings=CDCS_SETTINGS, runs=runs), indent=1) + '\n')
    print(f"wrote {len(runs)} runs to {args.out}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
