"""The report of a commute comparison, read from the recorded bags (not from in-memory
results): the paper's Table 3 per strategy and more, a CSV, report.md and figures like
the paper's Fig. 4.

Per run (one bag): Ah throughput, fuel mass and final SoC from the last PlantState;
mean C-rate = mean |I| / Q over the trip (1/h); energy cost = fuel x 2.35 EUR/kg plus the
battery's net terminal energy x 0.12 EUR/kWh (integral of battery power over the states);
engine starts; speed-tracking RMS error (speed vs the replayed reference); faults; and
the plan's compute time and size from its /phev/plan message. Per strategy: Ah and fuel
summed over the validation trips, final SoC and C-rate averaged, as in Table 3, and each
strategy's change against CDCS in %.

Two yardsticks, written by the commute runner, each a row of the table over the same
trips: the hindsight bound (out/bounds: the DP on each validation trip as driven, costed
with the plant's own physics, phev_planner.plant_physics) and the constant-lambda oracle
(out/oracle: the ECMS in the plant with the one constant lambda* that ends the trip at
x_f, phev_ecms.oracle). For each strategy the share of each one's saving against CDCS
it realises, and the plans' lambda0 beside the trips' lambda*.
"""

import csv
import math
import os
from functools import lru_cache
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from phev_bringup.run_spec import CDCS_LAMBDA0_KEY
from phev_bringup.strategies import RUN_STRATEGIES
from phev_bringup.yardsticks import BOUND_REPLAY_DIR, BOUNDS_DIR, ORACLE_DIR
from phev_core import topics
from phev_core.charge_balance import SOC_TARGET_TOLERANCE, fuel_at_target, kg_per_unit_soc, misses_target
from phev_core.errors import InputError
from phev_core.output import write_atomically
from phev_core.plan import METHOD_BY_ID
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, energy_cost_eur
from phev_plant_sim.plant import FUEL_LHV_J_PER_KG, LEDGER_KEY, EnergyLedger, ledger_from_text

BOUND = 'hindsight_bound'
BOUND_REPLAY = 'hindsight_bound_replay'
ORACLE = 'constant_lambda_oracle'
YARDSTICKS = (ORACLE, BOUND_REPLAY, BOUND)
STRATEGY_ORDER = tuple(RUN_STRATEGIES)
TABLE_ORDER = STRATEGY_ORDER + YARDSTICKS
STRATEGY_LABELS = {**{name: strategy.label for name, strategy in RUN_STRATEGIES.items()},
                   ORACLE: 'constant-lambda oracle (lambda* in hindsight, no feedback)',
                   BOUND_REPLAY: "hindsight bound's decisions replayed in the plant",
                   BOUND: 'hindsight bound (DP on the plant physics, trip as driven)'}


@dataclass
class RunFigures:
    name: str
    strategy: str
    trip: str
    complete: bool
    ah_throughput: float = math.nan
    fuel_kg: float = math.nan
    final_soc: float = math.nan
    mean_c_rate: float = math.nan
    cost_eur: float = math.nan
    engine_starts: int = 0
    speed_rms_kmh: float = math.nan
    fault_steps: int = 0
    plan_solve_s: float = math.nan
    plan_bytes: int = 0
    duration_s: float = math.nan
    distance_km: float = math.nan
    problem: str = ''
    route_id: str = ''
    plan_method: str = ''
    final_soc_target: float = math.nan     # x_f of the run's plan
    plan_lambda0: float = math.nan         # EUR per unit SoC
    law_lambda0: float = math.nan          # the lambda0 the law priced charge with (a calibrated law's is scaled)
    fuel_corrected_kg: float = math.nan    # fuel charge-balanced to x_f (see charge_balance)
    misses_target: bool = False            # final SoC below x_f - SOC_TARGET_TOLERANCE
    capacity_ah: float = math.nan
    model_fuel_kg: float = math.nan        # the quasi-static model along this run's trajectory
    model_ah_throughput: float = math.nan
    model_soc_drop: float = math.nan       # its net SoC drop (initial - final) there
    plant_soc_drop: float = math.nan       # the plant's over the same steps
    lambda_star: float = math.nan          # the oracle's constant lambda (EUR per unit SoC)
    jam: tuple = None            # (start s, end s, position m) of a disturbance
    after_jam: dict = field(default_factory=dict)
    trace: dict = field(default_factory=dict)
    reference: dict = field(default_factory=dict)
    ledger: object = None        # the plant's EnergyLedger of the run (None: the bound's DP, an older bag)


@lru_cache(maxsize=8)
def vehicle_capacity_ah(vehicle_path=''):
    """Cell capacity in Ah of the vehicle a run used ('' = phev_core's Table 1 vehicle)."""
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    return load_vehicle(vehicle_path or default_vehicle_path()).cell_capacity_c / 3600.0


@lru_cache(maxsize=8)
def vehicle_models(vehicle_path=''):
    """The quasi-static model and the plant's motor of the vehicle a run used."""
    from phev_core.components import Motor
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    vehicle = load_vehicle(vehicle_path or default_vehicle_path())
    return fit_quasi_static_model(vehicle), Motor(vehicle, vehicle.motor_max_speed)


def model_figures(figures, arrays, vehicle_path):
    """The quasi-static model's fuel and Ah along the run's own trajectory: the step from
    state k to k+1 at state k's speed, gear, SoC and engine state with state k+1's engine
    state, torques and current (phev_plant_sim.model_check)."""
    from phev_plant_sim.model_check import model_along_states

    if len(arrays['time']) < 3:
        return
    model, motor = vehicle_models(vehicle_path)
    dt = float(np.median(np.diff(arrays['time'])))
    (figures.model_fuel_kg, figures.model_soc_drop, figures.model_ah_throughput,
     figures.plant_soc_drop) = model_along_states(model, motor, dt, arrays)


def _follows_calibration(strategy, plan_msg):
    """Whether a run's law priced charge with its plan's calibration (the price scale)."""
    from phev_ecms.equivalence import LAWS

    run_strategy = RUN_STRATEGIES.get(strategy)
    law = LAWS.get(run_strategy.law) if run_strategy else None
    return law is not None and law.needs_calibration and int(plan_msg.calibration_trips) > 0


def read_run(bag_dir, capacity_ah=None):
    """Figures of one run bag; ``capacity_ah`` None: of the vehicle the run recorded."""
    from phev_core.bag_reader import BagMessages
    from phev_core.bag_types import typestore

    store = typestore()
    bag_dir = Path(bag_dir)
    metadata_path = bag_dir / 'metadata.yaml'
    if not metadata_path.is_file():
        raise InputError(bag_dir, 'metadata.yaml', str(metadata_path), 'not a run bag')
    try:
        info = yaml.safe_load(metadata_path.read_text())['rosbag2_bagfile_information']
        custom = info.get('custom_data') or {}
        if not isinstance(custom, dict):
            raise TypeError(f"custom_data is a {type(custom).__name__}, not a mapping")
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as error:
        raise InputError(metadata_path, 'rosbag2_bagfile_information', str(metadata_path),
                         f"not a rosbag2 metadata file ({type(error).__name__}: {error})") from None
    custom = {str(key): str(value) for key, value in custom.items()}
    vehicle = custom.get('phev.vehicle', '')        # relative to the bag (absolute in older bags)
    vehicle_path = str(bag_dir / vehicle) if vehicle else ''
    if capacity_ah is None:
        capacity_ah = vehicle_capacity_ah(vehicle_path)
    name = custom.get('phev.run', bag_dir.name)
    figures = RunFigures(name=name, strategy=custom.get('phev.strategy', '?'),
                         trip=Path(custom.get('phev.trip_bag', '?')).name, complete=False, capacity_ah=capacity_ah)
    if LEDGER_KEY in custom:
        try:
            figures.ledger = ledger_from_text(custom[LEDGER_KEY])
        except ValueError as error:
            raise InputError(metadata_path, f'custom_data.{LEDGER_KEY}', custom[LEDGER_KEY][:80], str(error)) from None
    if 'phev.jam_end_s' in custom:
        figures.jam = (float(custom['phev.jam_start_s']), float(custom['phev.jam_end_s']),
                       float(custom['phev.jam_position_m']))
    fields = ('soc', 'battery_current_a', 'battery_power_w', 'speed_mps', 'speed_reference_mps', 'position_m',
              'fuel_used_kg', 'engine_on', 'motor_speed_radps', 'gear', 'engine_torque_nm', 'motor_torque_nm')
    columns, last, plan = _read_states_fast(bag_dir, fields, store)
    if columns is None:
        columns, last, plan = {k: [] for k in fields + ('time',)}, None, None
        messages = BagMessages(bag_dir)
        try:
            for topic, msgtype, _, raw in messages:
                if topics.STATE.matches(topic):
                    msg = store.deserialize_cdr(raw, msgtype)
                    columns['time'].append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                    for k in fields:
                        columns[k].append(getattr(msg, k))
                    last = msg
                elif topics.PLAN.matches(topic):
                    plan = (store.deserialize_cdr(raw, msgtype), len(raw))
        except Exception as error:     # a bag cut short: report what was read
            figures.problem = f'bag ends early ({type(error).__name__}: {error})'
        if messages.recovered:
            figures.problem = messages.recovered
    if last is None:
        figures.problem = figures.problem or 'no plant state recorded'
        return figures
    arrays = {k: np.asarray(v, float) for k, v in columns.items()}
    dt = np.diff(arrays['time'])
    figures.complete = bool(last.trip_finished)
    if not figures.complete and not figures.problem:
        figures.problem = 'run stopped before the end of the trip'
    figures.ah_throughput = float(last.ah_throughput_ah)
    figures.fuel_kg = float(last.fuel_used_kg)
    figures.final_soc = float(last.soc)
    duration = float(arrays['time'][-1] - arrays['time'][0])
    figures.duration_s = duration
    figures.distance_km = float(last.position_m) / 1000.0
    figures.mean_c_rate = float(np.sum(np.abs(arrays['battery_current_a'][:-1]) * dt) / max(duration, 1e-9)
                                / capacity_ah)
    figures.cost_eur = energy_cost_eur(figures.fuel_kg, float(np.sum(arrays['battery_power_w'][:-1] * dt)))
    figures.engine_starts = int(last.engine_starts)
    figures.speed_rms_kmh = float(np.sqrt(np.mean((arrays['speed_mps'] - arrays['speed_reference_mps']) ** 2)) * 3.6)
    figures.fault_steps = int(last.fault_count)
    model_figures(figures, arrays, vehicle_path)
    if plan is not None:
        figures.plan_solve_s, figures.plan_bytes = float(plan[0].solve_time_s), plan[1]
        figures.route_id = plan[0].route_id
        figures.plan_method = METHOD_BY_ID.get(int(plan[0].method), '?')
        figures.final_soc_target = float(plan[0].final_soc)
        figures.plan_lambda0 = float(plan[0].lambda0)
        figures.law_lambda0 = figures.plan_lambda0 * (float(plan[0].calibration_price_scale)
                                                      if _follows_calibration(figures.strategy, plan[0]) else 1.0)
        # the reference the run's law pulls to: a calibrated law's calibration carries its own
        calibrated = np.asarray(plan[0].calibration_soc_reference, float)
        own = calibrated if calibrated.size and _follows_calibration(figures.strategy, plan[0]) else \
            np.asarray(plan[0].soc_reference, float)
        figures.reference = {'position_km': np.asarray(plan[0].segment_boundaries_m) / 1000.0, 'soc': own}
    if CDCS_LAMBDA0_KEY in custom:
        try:
            figures.law_lambda0 = float(custom[CDCS_LAMBDA0_KEY])       # the vehicle's price, not the plan's
        except ValueError:
            raise InputError(metadata_path, f'custom_data.{CDCS_LAMBDA0_KEY}', custom[CDCS_LAMBDA0_KEY],
                             'not a number') from None
    if figures.jam is not None:
        t = arrays['time'] - arrays['time'][0]
        after = t >= figures.jam[1]
        if after.any():
            soc_after = arrays['soc'][after]
            charging = np.diff(soc_after) > 0
            engine = arrays['engine_on'][after][1:] > 0
            figures.after_jam = {
                'soc_at_jam_end': float(soc_after[0]),
                'fuel_after_kg': float(arrays['fuel_used_kg'][-1] - arrays['fuel_used_kg'][after][0]),
                'engine_charge_soc': float(np.sum(np.diff(soc_after)[charging & engine])),
            }
    keep = slice(None, None, 100)
    figures.trace = {'time': arrays['time'][keep], 'position_km': arrays['position_m'][keep] / 1000.0,
                     'soc': arrays['soc'][keep], 'speed_kmh': arrays['speed_mps'][keep] * 3.6,
                     'reference_kmh': arrays['speed_reference_mps'][keep] * 3.6}
    return figures




def _read_states_fast(bag_dir, fields, store):
    """(columns, last state, (plan, bytes)) of a closed run bag whose states all have one
    layout, read as whole arrays (phev_core.bag_reader.topic_rows, cdr_layout); (None,
    None, None) when the bag needs the message-by-message path."""
    from rosbags.rosbag2 import Reader

    from phev_core.bag_reader import topic_rows
    from phev_core.cdr_layout import MessageLayout

    rows = topic_rows(bag_dir, topics.STATE)
    if rows is None:
        return None, None, None
    payloads, _ = rows
    try:
        layout = MessageLayout.of_message(topics.STATE.type, payloads[0].tobytes(), store)
        states = layout.decode(payloads)
        last = store.deserialize_cdr(payloads[-1].tobytes(), topics.STATE.type)
        plans = topic_rows(bag_dir, topics.PLAN)         # one plan, or several of one size
        if plans is not None:
            raws = [plans[0][-1].tobytes()]
        else:                                            # none, or re-planned to another size
            with Reader(bag_dir) as reader:
                connections = [c for c in reader.connections if topics.PLAN.matches(c.topic)]
                raws = [raw for _, _, raw in reader.messages(connections=connections)] if connections else []
    except Exception:                   # anything unexpected: the careful path decides
        return None, None, None
    plan = (store.deserialize_cdr(raws[-1], topics.PLAN.type), len(raws[-1])) if raws else None
    columns = {k: states[k] for k in fields}
    columns['time'] = states['header.stamp.sec'] + states['header.stamp.nanosec'] * 1e-9
    return columns, last, plan


def charge_balance(runs):
    """Fuel corrected to the final SoC target, the same way for every run of a comparison:
    fuel + (x_f - x_end) |lambda0| / fuel price, with lambda0 (EUR per unit SoC) of the
    detailed plan, i.e. the plan's marginal cost of charge turned into fuel at the fuel
    price (a deficit costs the fuel that recharges it; a surplus is credited). Returns the
    factor in kg per unit SoC (nan without a plan)."""
    lambdas = [r.plan_lambda0 for r in runs if r.plan_method == 'detailed' and math.isfinite(r.plan_lambda0)] or \
              [r.plan_lambda0 for r in runs if math.isfinite(r.plan_lambda0) and r.plan_lambda0 < 0]
    factor = kg_per_unit_soc(lambdas[0]) if lambdas else math.nan
    for r in runs:
        if r.complete and math.isfinite(factor) and math.isfinite(r.final_soc_target):
            r.fuel_corrected_kg = fuel_at_target(r.fuel_kg, r.final_soc, r.final_soc_target, factor)
            r.misses_target = misses_target(r.final_soc, r.final_soc_target)
    return factor


def systematic_misses(runs):
    """Strategies that end below x_f on every trip they completed (two or more): a property
    of the strategy, not of a trip, so they do not take trips out of the table; they stay in
    it over the same trips, fuel charge-corrected and flagged."""
    strategies = {r.strategy for r in runs}
    return {s for s in strategies
            if sum(r.complete for r in runs if r.strategy == s) >= 2
            and all(r.misses_target for r in runs if r.strategy == s and r.complete)}


def headline_trips(runs):
    """Trips that enter the comparison: complete for every strategy that ran, none of its
    runs missing x_f (but for ``systematic_misses``). Returns (trips, {excluded trip: reason})."""
    strategies = {r.strategy for r in runs}
    flagged = systematic_misses(runs)
    trips, excluded = [], {}
    for trip in sorted({r.trip for r in runs}):
        mine = {r.strategy: r for r in runs if r.trip == trip}
        reasons = [f"{s}: {'no run' if s not in mine else 'incomplete'}" for s in sorted(strategies)
                   if s not in mine or not mine[s].complete]
        reasons += [f"{r.strategy} ends at SoC {r.final_soc:.3f}, below x_f = {r.final_soc_target:.2f}"
                    for r in mine.values() if r.complete and r.misses_target and r.strategy not in flagged]
        if reasons:
            excluded[trip] = '; '.join(reasons)
        else:
            trips.append(trip)
    return trips, excluded


def read_bounds(out_dir, capacity_ah):
    """The hindsight bounds of a comparison as rows like a run's; and {trip: why none}."""
    from phev_planner.hindsight import HindsightBound

    folder = Path(out_dir) / BOUNDS_DIR
    rows, missing = [], {}
    if not folder.is_dir():
        return rows, missing
    for path in sorted(folder.glob('*.error')):
        missing[path.stem] = path.read_text().strip()
    for path in sorted(folder.glob('*.json')):
        b = HindsightBound.load(path)
        rows.append(RunFigures(
            name=f"{b.trip}_{BOUND}", strategy=BOUND, trip=b.trip, complete=True, ah_throughput=b.ah_throughput,
            fuel_kg=b.fuel_kg, final_soc=b.final_soc, mean_c_rate=b.mean_c_rate, cost_eur=b.cost_eur,
            engine_starts=b.engine_starts, speed_rms_kmh=0.0, plan_solve_s=b.solve_time_s, plan_bytes=0,
            duration_s=float(b.stages), distance_km=float(b.position_km[-1]), final_soc_target=b.final_soc_target,
            plan_method='dp on the trip', capacity_ah=capacity_ah,
            trace={'position_km': np.asarray(b.position_km), 'soc': np.asarray(b.soc)}))
    return rows, missing


def _read_plant_runs(out_dir, folder_name, strategy, kind, extra):
    """Rows like a run's from the JSON files of a yardstick that drove the plant (the
    oracle, the bound's replay): their common figures, the energy ledger, and what
    ``extra(o)`` adds (RunFigures fields)."""
    import json

    folder = Path(out_dir) / folder_name
    rows = []
    for path in sorted(folder.glob('*.json')) if folder.is_dir() else []:
        try:
            o = json.loads(path.read_text())
            rows.append(RunFigures(
                name=f"{o['trip']}_{strategy}", strategy=strategy, trip=o['trip'], complete=True,
                ah_throughput=o['ah_throughput'], fuel_kg=o['fuel_kg'], final_soc=o['final_soc'],
                mean_c_rate=o['mean_c_rate'], cost_eur=o['cost_eur'], engine_starts=o['engine_starts'],
                speed_rms_kmh=o['speed_rms_kmh'], plan_solve_s=o['seconds'], final_soc_target=o['final_soc_target'],
                ledger=EnergyLedger(**o['energy']) if o.get('energy') else None, **extra(o)))
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise InputError(path, kind, str(path), f"not {kind} file ({type(error).__name__}: {error})") from None
    return rows


def read_oracles(out_dir, capacity_ah):
    """The constant-lambda oracle's runs of a comparison as rows like a run's."""
    return _read_plant_runs(out_dir, ORACLE_DIR, ORACLE, 'an oracle', lambda o: dict(
        plan_method='constant lambda', capacity_ah=capacity_ah, lambda_star=o['lambda_star'],
        problem='' if o['within_tolerance'] else 'no constant lambda ends within the tolerance of x_f'))


def read_bound_replays(out_dir, capacity_ah):
    """The hindsight bound's decisions replayed in the plant (phev_bringup.yardsticks) as
    rows like a run's."""
    return _read_plant_runs(out_dir, BOUND_REPLAY_DIR, BOUND_REPLAY, 'a bound replay', lambda o: dict(
        plan_method=f"the bound's decisions ({o['gears']} gears)", capacity_ah=capacity_ah))


def summarise(runs, trips):
    """Per strategy: totals and means over the headline ``trips`` (like for like), the
    charge-corrected fuel (``charge_balance`` done), the per-trip change of corrected
    fuel against CDCS, and the share of the hindsight bound's saving (where the bound
    covers every headline trip)."""
    base = {r.trip: r for r in runs if r.strategy == 'cdcs' and r.trip in trips}
    table = {}
    for strategy in TABLE_ORDER:
        done = [r for r in runs if r.strategy == strategy and r.trip in trips]
        if not done:
            continue
        per_trip = [change(r.fuel_corrected_kg, base[r.trip].fuel_corrected_kg) for r in done if r.trip in base]
        table[strategy] = {
            'runs': len(done),
            'ran': sum(1 for r in runs if r.strategy == strategy),
            'ah_throughput': sum(r.ah_throughput for r in done),
            'fuel_kg': sum(r.fuel_kg for r in done),
            'fuel_corrected_kg': sum(r.fuel_corrected_kg for r in done),
            'per_trip_change': (float(np.mean(per_trip)), float(np.std(per_trip))) if per_trip else (math.nan, math.nan),
            'final_soc': float(np.mean([r.final_soc for r in done])),
            'c_rate': float(np.mean([r.mean_c_rate for r in done])),
            'cost_eur': sum(r.cost_eur for r in done),
            'engine_starts': sum(r.engine_starts for r in done),
            'speed_rms_kmh': float(np.sqrt(np.mean([r.speed_rms_kmh ** 2 for r in done]))),
            'plan_solve_s': done[0].plan_solve_s if strategy not in YARDSTICKS else sum(r.plan_solve_s for r in done),
            'plan_bytes': done[0].plan_bytes,
        }
    for yardstick in YARDSTICKS:
        if yardstick in table and table[yardstick]['runs'] < len(trips):
            del table[yardstick]            # not like for like: the report says which trips lack one
    bound, oracle, cdcs = table.get(BOUND), table.get(ORACLE), table.get('cdcs')
    for row in table.values():
        row['bound_share_fuel'] = row['bound_share_ah'] = row['oracle_share_fuel'] = math.nan
        if cdcs is None:
            continue
        if bound is not None:
            fuel_saving = cdcs['fuel_corrected_kg'] - bound['fuel_corrected_kg']
            ah_saving = cdcs['ah_throughput'] - bound['ah_throughput']
            if fuel_saving > 0:
                row['bound_share_fuel'] = (cdcs['fuel_corrected_kg'] - row['fuel_corrected_kg']) / fuel_saving * 100
            if ah_saving > 0:
                row['bound_share_ah'] = (cdcs['ah_throughput'] - row['ah_throughput']) / ah_saving * 100
        if oracle is not None and cdcs['fuel_corrected_kg'] - oracle['fuel_corrected_kg'] > 0:
            row['oracle_share_fuel'] = ((cdcs['fuel_corrected_kg'] - row['fuel_corrected_kg'])
                                        / (cdcs['fuel_corrected_kg'] - oracle['fuel_corrected_kg']) * 100)
    return table


def change(value, base):
    return (value - base) / base * 100.0 if base else math.nan


def format_table(table, scenario='', synthetic=False, flagged=()):
    base = table.get('cdcs')
    title = (f"Simulation results{' - ' + scenario if scenario else ''}{', SYNTHETIC trips' if synthetic else ''} "
             f"({max((row['runs'] for row in table.values()), default=0)} validation trips, like for like)")
    lines = [title, '',
             '| strategy | runs | Ah throughput | fuel kg | fuel kg at x_f | final SoC (mean) | C-rate (mean) | cost EUR '
             '| engine starts | speed RMS km/h | plan s | plan bytes | fuel at x_f vs CDCS | per trip (mean +- sd) '
             '| Ah vs CDCS | share of the oracle\'s fuel saving | share of the bound\'s fuel saving '
             '| share of its Ah saving |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for strategy, row in table.items():
        fuel_change = f"{change(row['fuel_corrected_kg'], base['fuel_corrected_kg']):+.1f} %" if base else '-'
        ah_change = f"{change(row['ah_throughput'], base['ah_throughput']):+.1f} %" if base else '-'
        mean, sd = row['per_trip_change']
        per_trip = f"{mean:+.1f} +- {sd:.1f} %" if base and math.isfinite(mean) else '-'
        label = STRATEGY_LABELS.get(strategy, strategy) + (' (MISSES x_f on every trip)' if strategy in flagged else '')
        lines.append(f"| {label} | {row['runs']} of {row['ran']} "
                     f"| {row['ah_throughput']:.1f} | {row['fuel_kg']:.3f} | {row['fuel_corrected_kg']:.3f} "
                     f"| {row['final_soc']:.3f} | {row['c_rate']:.2f} | {row['cost_eur']:.3f} | {row['engine_starts']} "
                     f"| {row['speed_rms_kmh']:.2f} | {row['plan_solve_s']:.2f} | {row['plan_bytes']} "
                     f"| {fuel_change} | {per_trip} | {ah_change} | {share(row['oracle_share_fuel'])} "
                     f"| {share(row['bound_share_fuel'])} | {share(row['bound_share_ah'])} |")
    return '\n'.join(lines)


PRECOMPUTED = ('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'cost_to_go_pi', 'soc_ref_detailed_cal',
               'soc_ref_simplified_cal', 'cost_to_go_cal', 'cost_to_go_expected_cal')
# the cost-to-go results against the SoC-reference result of the same kind (the paper's laws,
# the calibrated laws): within 1.5 % of each other is the target (the paper: 5.45 vs 5.41 kg)
SOC_REF_VS_COST_TO_GO = (('cost_to_go', 'soc_ref_detailed'), ('cost_to_go_pi', 'soc_ref_detailed'),
                         ('cost_to_go_cal', 'soc_ref_detailed_cal'), ('cost_to_go_expected_cal', 'soc_ref_detailed_cal'))


def share_verdict(value, target):
    """A share (per cent) against its target: '84 % (met)', or with the miss to a tenth of a
    point, '79.6 % (MISSED by 0.4 points)' (rounded to whole per cents, a miss of 0.4 would
    read '80 % (MISSED by 0 points)'); '-' without a value."""
    if not math.isfinite(value):
        return '-'
    if value >= target:
        return f"{value:.0f} % (met)"
    return f"{value:.1f} % (MISSED by {target - value:.1f} points)"


def gap_verdict(gap, limit=1.5):
    """A fuel difference (per cent) against 'within +-limit %'."""
    return f"{gap:+.2f} % fuel at x_f ({'met' if abs(gap) <= limit else f'MISSED by {abs(gap) - limit:.2f} points'}; " \
           f"target within {limit:g} %)"


def targets_text(runs, table, trips):
    """The paper's claim as measurable targets, each with its margin: every precomputed
    strategy beats CDCS on charge-corrected fuel on every trip; >= 70 % of the hindsight
    bound's fuel saving and >= 60 % of its Ah saving; the SoC-reference and cost-to-go
    results within 1.5 % of each other (the paper: 5.45 vs 5.41 kg), the paper's laws and
    the calibrated ones each; and the calibrated plans' own: every trip within 0.005 of x_f, >= 80 %
    of the constant-lambda oracle's saving per route and >= 60 % on every trip."""
    if 'cdcs' not in table:
        return ''
    cdcs = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == 'cdcs' and r.trip in trips}
    oracle = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == ORACLE and r.trip in trips}
    lines = ['', '', '## Targets (the paper\'s claim; the calibrated plans\': >= 80 % of the oracle\'s saving)', '']
    for strategy in (s for s in PRECOMPUTED if s in table):
        row = table[strategy]
        mine = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == strategy and r.trip in trips}
        beaten = sum(1 for trip in mine if trip in cdcs and mine[trip] < cdcs[trip])
        landed = [r for r in runs if r.strategy == strategy and r.trip in trips
                  and abs(r.final_soc - r.final_soc_target) <= SOC_TARGET_TOLERANCE]
        per_trip = [(cdcs[t] - mine[t]) / (cdcs[t] - oracle[t]) * 100.0 for t in mine
                    if t in cdcs and t in oracle and cdcs[t] - oracle[t] > 0]
        lowest = f"{share_verdict(min(per_trip), 60)} (target >= 60 %)" if per_trip else '-'
        lines.append(f"- {STRATEGY_LABELS[strategy]}: beats CDCS on {beaten} of {len(mine)} trips"
                     f"{'' if beaten == len(mine) else ' (MISSED)'}; ends within {SOC_TARGET_TOLERANCE} of x_f on "
                     f"{len(landed)} of {len(mine)}{'' if len(landed) == len(mine) else ' (MISSED)'}; share of the "
                     f"oracle's fuel saving {share_verdict(row['oracle_share_fuel'], 80)} (target >= 80 %), lowest "
                     f"per trip {lowest}; share of the bound's fuel saving "
                     f"{share_verdict(row['bound_share_fuel'], 70)} (target >= 70 %), of its Ah saving "
                     f"{share_verdict(row['bound_share_ah'], 60)} (target >= 60 %)")
    for strategy, reference in SOC_REF_VS_COST_TO_GO:
        if strategy in table and reference in table:
            gap = change(table[strategy]['fuel_corrected_kg'], table[reference]['fuel_corrected_kg'])
            lines.append(f"- {STRATEGY_LABELS[strategy]} vs {STRATEGY_LABELS[reference]}: {gap_verdict(gap)}")
    if BOUND not in table:
        lines.append('- no hindsight bound for every trip of the table: shares not computed')
    return '\n'.join(lines)


def price_of_charge_text(runs, trips):
    """The oracle's lambda* per trip beside each plan's lambda0 (EUR per unit SoC): a plan
    whose lambda0 is less negative than lambda* prices charge too cheaply (spends it early)."""
    oracles = sorted((r for r in runs if r.strategy == ORACLE), key=lambda r: r.trip)
    if not oracles:
        return ''
    lines = ['', '', '## Price of charge (EUR per unit SoC)', '',
             '| trip | oracle lambda* | oracle final SoC | ' + ' | '.join(
                 f"{STRATEGY_LABELS[s]} lambda0" for s in STRATEGY_ORDER
                 if any(r.strategy == s and math.isfinite(r.law_lambda0) for r in runs)) + ' |']
    planned = [s for s in STRATEGY_ORDER if any(r.strategy == s and math.isfinite(r.law_lambda0) for r in runs)]
    lines.append('|' + '---|' * (3 + len(planned)))
    for o in oracles:
        lambdas = []
        for strategy in planned:
            run = next((r for r in runs if r.strategy == strategy and r.trip == o.trip), None)
            lambdas.append(f"{run.law_lambda0:.3f}" if run is not None and math.isfinite(run.law_lambda0) else '-')
        lines.append(f"| {o.trip}{'' if o.trip in trips else ' (not in the table)'} | {o.lambda_star:.3f} "
                     f"| {o.final_soc:.4f}{'' if not o.problem else ' (' + o.problem + ')'} | " + ' | '.join(lambdas) + ' |')
    return '\n'.join(lines)


def model_agreement(run):
    """The quasi-static model's fuel and Ah along the run against the plant's, in %, and its
    net SoC drop minus the plant's (the quantity the planners trade)."""
    if not math.isfinite(run.model_fuel_kg):
        return '-'
    fuel = f"{change(run.model_fuel_kg, run.fuel_kg):+.1f} %" if run.fuel_kg > 0 else 'no fuel'
    return (f"{fuel}, {change(run.model_ah_throughput, run.ah_throughput):+.1f} %, "
            f"{run.model_soc_drop - run.plant_soc_drop:+.4f}")


# The loss ledger's columns: (heading, EnergyLedger fields summed, unit): fuel by what the
# engine did in kg, the drivetrain's losses in MJ
FUEL_MODES = (('at standstill', 'fuel_standstill'), ('charging', 'fuel_charging'), ('engine only', 'fuel_engine_only'),
              ('motor assisting', 'fuel_assist'), ('starts', 'fuel_starts'))
LOSSES = (('motor and inverter', ('motor_loss',)), ('battery resistive', ('battery_resistive_loss',)),
          ('brakes', ('brake_dissipation',)), ('clutch', ('clutch_loss',)),
          ('gearbox and final drive', ('gearbox_loss', 'final_drive_loss')))


def ledger_totals(runs, strategy, trips):
    """The EnergyLedger of ``strategy`` summed over ``trips`` (None unless every one has a ledger)."""
    mine = [r for r in runs if r.strategy == strategy and r.trip in trips and r.complete]
    if not mine or len(mine) < len(trips) or any(r.ledger is None for r in mine):
        return None
    names = EnergyLedger.__dataclass_fields__
    return EnergyLedger(**{name: sum(getattr(r.ledger, name) for r in mine) for name in names})


def ledger_text_table(runs, trips):
    """The loss ledger per strategy over the table's trips: where the fuel went (kg, by what
    the engine was doing), the engine's mean efficiency while on, the drivetrain's losses
    (MJ) and Ah; from the plant's EnergyLedger of each run (the bound's DP has none: its
    replay in the plant stands for it)."""
    lines = ['', '', f"## Loss ledger (the plant's energy ledger, summed over the {len(trips)} trips of the table)", '',
             '| strategy | ' + ' | '.join(f"fuel {heading} kg" for heading, _ in FUEL_MODES)
             + ' | engine efficiency while on | ' + ' | '.join(f"{heading} MJ" for heading, _ in LOSSES)
             + ' | Ah | balance: supplied - accounted |',
             '|---' * (len(FUEL_MODES) + len(LOSSES) + 4) + '|']
    for strategy in TABLE_ORDER:
        total = ledger_totals(runs, strategy, trips)
        if total is None:
            continue
        ah = sum(r.ah_throughput for r in runs if r.strategy == strategy and r.trip in trips)
        fuel = [getattr(total, name) / FUEL_LHV_J_PER_KG for _, name in FUEL_MODES]
        losses = [sum(getattr(total, name) for name in names) / 1e6 for _, names in LOSSES]
        balance = (total.supplied - total.accounted) / total.supplied * 100 if total.supplied else math.nan
        efficiency = total.engine_efficiency
        efficiency = f"{efficiency * 100:.1f} %" if math.isfinite(efficiency) else '-'
        lines.append(f"| {STRATEGY_LABELS.get(strategy, strategy)} | " + ' | '.join(f"{x:.3f}" for x in fuel)
                     + f" | {efficiency} | " + ' | '.join(f"{x:.2f}" for x in losses)
                     + f" | {ah:.1f} | {balance:+.3f} % |")
    return '\n'.join(lines) if len(lines) > 5 else ''


def share(value):
    return f"{value:.0f} %" if math.isfinite(value) else '-'


def write_report(out_dir, runs, table, excluded, kg_per_soc, scenario='', never_ran=(), synthetic=False,
                 bounds_missing=None):
    """report.md, report.csv and the figures; ``excluded`` and ``kg_per_soc`` as returned
    by ``headline_trips`` and ``charge_balance``."""
    out_dir = Path(out_dir)
    flagged = systematic_misses([r for r in runs if r.strategy not in YARDSTICKS])
    text = format_table(table, scenario, synthetic, flagged)
    if flagged:
        text += '\n\nMISSES x_f ON EVERY TRIP (kept in the table over the same trips, fuel corrected from its final ' \
                'SoC, flagged):\n' + '\n'.join(
                    f"- {STRATEGY_LABELS.get(s, s)}: final SoC " + ', '.join(
                        f"{r.final_soc:.3f}" for r in sorted(runs, key=lambda r: r.trip) if r.strategy == s and r.complete)
                    + f" against x_f - {SOC_TARGET_TOLERANCE}" for s in sorted(flagged))
    if excluded:
        text += '\n\nLEFT OUT OF THE TABLE (like for like; listed, not hidden):\n' + '\n'.join(
            f"- {trip}: {reason}" for trip, reason in excluded.items())
    strategies_missing = [s for s in STRATEGY_ORDER if any(r.strategy == s for r in runs) and s not in table]
    if never_ran or strategies_missing:
        text += '\n\n' + '\n'.join(
            ([f"NOT IN THE TABLE: {', '.join(STRATEGY_LABELS[s] for s in strategies_missing)} (no complete run)"]
             if strategies_missing else []) +
            ([f"NEVER RAN: {', '.join(never_ran)}"] if never_ran else []))
    if bounds_missing:
        text += '\n\nNO HINDSIGHT BOUND for ' + '; '.join(f"{trip}: {why}" for trip, why in bounds_missing.items())
    text += targets_text(runs, table, [t for t in {r.trip for r in runs} if t not in excluded])
    text += price_of_charge_text(runs, [t for t in {r.trip for r in runs} if t not in excluded])
    text += ledger_text_table(runs, sorted(t for t in {r.trip for r in runs} if t not in excluded))
    failed = [r for r in runs if not r.complete]
    details = ['', '## Runs', '', '| run | trip | km | min | fuel kg | final SoC | Ah | C-rate | cost EUR | starts '
               '| speed RMS km/h | faults | model vs plant: fuel, Ah, net SoC drop | status |',
               '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in sorted(runs, key=lambda r: (r.trip, STRATEGY_ORDER.index(r.strategy) if r.strategy in STRATEGY_ORDER else 9)):
        details.append(f"| {r.name} | {r.trip} | {r.distance_km:.2f} | {r.duration_s / 60:.1f} | {r.fuel_kg:.3f} "
                       f"| {r.final_soc:.3f} | {r.ah_throughput:.2f} | {r.mean_c_rate:.2f} | {r.cost_eur:.3f} "
                       f"| {r.engine_starts} | {r.speed_rms_kmh:.2f} | {r.fault_steps} | {model_agreement(r)} "
                       f"| {'complete' if r.complete else 'FAILED: ' + r.problem} |")
    jammed = [r for r in runs if r.after_jam]
    if jammed:
        details += ['', '## Disturbance (paper Sec. 6)', '',
                    f"Standstill from {jammed[0].jam[0]:.0f} s to {jammed[0].jam[1]:.0f} s at {jammed[0].jam[2]:.0f} m.",
                    '', '| run | SoC at the end of the jam | fuel after the jam kg | SoC charged by the engine after it |',
                    '|---|---|---|---|']
        for r in jammed:
            a = r.after_jam
            details.append(f"| {r.name} | {a['soc_at_jam_end']:.3f} | {a['fuel_after_kg']:.3f} | "
                           f"{a['engine_charge_soc']:.4f} |")
    notes = ['', 'Fuel at 2.35 EUR/kg (1.75 EUR/l, 0.745 kg/l), electricity at 0.12 EUR/kWh of net battery energy. '
             f"C-rate: mean |I| / {runs[0].capacity_ah:g} Ah over the trip. "
             'Figures: fig_speed.png, fig_soc_reference.png, fig_soc.png, fig_ledger.png.',
             f"Like for like: the table sums only the trips every strategy completed without ending more than "
             f"{SOC_TARGET_TOLERANCE} below its plan's x_f. Fuel at x_f = fuel + (x_f - final SoC) |lambda0| / "
             f"{FUEL_PRICE_EUR_PER_KG:.2f} EUR/kg, lambda0 of the detailed plan ({kg_per_soc:.3f} kg per unit "
             "SoC here): the fuel that recharges a deficit (a surplus is credited); the % against CDCS use it.",
             "Hindsight bound: the DP (Sec. 3.2) on each validation trip exactly as driven (1 s stages, standstill "
             "kept, restart fuel per start), each stage costed with the plant's own physics (fuel map, completed "
             "motor loss map with the idle inverter, nonlinear OCV, aux and converter; phev_planner.plant_physics). "
             "The engine runs in the plant's own gear of each stage (the shift schedule on this trip, "
             "phev_plant_sim.replay.gear_schedule): no controller in the plant chooses its gear. Its freedoms "
             "beyond a causal controller: the whole trip known, a decision every 1 s (the paper's ECMS decides the "
             "engine every 2 s, the preview ECMS every 1 s), no engine torque lag, the logged speed itself. Share of the bound's saving = (CDCS - strategy) / (CDCS - bound), on "
             "fuel at x_f and on Ah.",
             "CDCS (the baseline): charge depleting at lambda 0 down to x_f + 0.025, then charge sustaining with "
             "the PI on x_f from the vehicle's own price of charge (the ECMS's cdcs_lambda0; -5.41 for the Table 1 "
             "vehicle: the constant lambda that sustains charge over WLTC class 3b, `cycle --mode cs-lambda`), "
             "the same on every route and whatever the plan (the paper's CDCS took the detailed plan's lambda0; "
             "runs without the phev.cdcs_lambda0 key in their bag's custom data were made that way).",
             "Bound replayed: the bound's decisions per 1 s stage (engine on/off, engine torque, inverter idle) "
             "driven feed-forward through the plant at 100 Hz (phev_plant_sim.replay): the motor takes the rest of "
             "each step's demand, the engine torque is sent one torque lag ahead. Its fuel at x_f beside the "
             "bound's shows the bound is reachable; what separates them is the demand within a stage (the DP "
             "costs its mean), the driver's speed error, the torque lag and the gear where the plant shifts within "
             "a stage.",
             "Loss ledger: the plant's energy ledger per run (phev_plant_sim.plant.EnergyLedger). Fuel by what the "
             "engine did in each 10 ms step: the car at a stop; moving with the battery charging (the load point "
             "shifted up); moving with the motor assisting from the battery; the engine alone (the rest); restarts. "
             "Engine efficiency while on: its shaft work over the fuel it burnt running (restarts excluded). The "
             "balance column is (fuel + battery chemical energy - every loss, aux, road load and kinetic change) / "
             "supplied.",
             f"Constant-lambda oracle: the ECMS in the plant with one constant lambda per trip and no feedback, "
             f"lambda* found by bisection so that the trip ends within 0.002 of x_f (phev_ecms.oracle; where a jump of "
             f"the final SoC leaves no such lambda, the closest run above x_f, flagged in the price-of-charge table). "
             f"Share of its saving = (CDCS - strategy) / (CDCS - oracle), on fuel at x_f.",
             "Model vs plant (per run): the quasi-static planning model evaluated at the run's own operating points "
             "(phev_plant_sim.model_check): its fuel and Ah against the plant's, and its net SoC drop minus the "
             "plant's."]
    if failed:
        notes.append(f"{len(failed)} run(s) did not complete and are left out of the table above.")
    write_atomically(out_dir / 'report.md', lambda path: path.write_text(text + '\n' + '\n'.join(details + notes) + '\n'))
    write_atomically(out_dir / 'report.csv', lambda path: write_csv(path, runs))
    plot_figures(out_dir, runs)
    return text


def write_csv(path, runs):
    """report.csv: one row per run (and per yardstick)."""
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['run', 'strategy', 'trip', 'complete', 'distance_km', 'duration_s', 'ah_throughput',
                         'fuel_kg', 'final_soc', 'mean_c_rate', 'cost_eur', 'engine_starts', 'speed_rms_kmh',
                         'fault_steps', 'plan_solve_s', 'plan_bytes', 'problem', 'final_soc_target',
                         'fuel_corrected_kg', 'misses_final_soc', 'model_fuel_kg', 'model_ah_throughput',
                         'model_soc_drop', 'plant_soc_drop', 'plan_lambda0', 'lambda_star']
                        + [f"ledger_{name}_j" for name in EnergyLedger.__dataclass_fields__]
                        + ['engine_efficiency_on'])
        for r in runs:
            number = lambda x: f'{x:.9g}'
            writer.writerow([r.name, r.strategy, r.trip, r.complete, number(r.distance_km), number(r.duration_s),
                             number(r.ah_throughput), number(r.fuel_kg), number(r.final_soc), number(r.mean_c_rate),
                             number(r.cost_eur), r.engine_starts, number(r.speed_rms_kmh), r.fault_steps,
                             number(r.plan_solve_s), r.plan_bytes, r.problem, number(r.final_soc_target),
                             number(r.fuel_corrected_kg), r.misses_target, number(r.model_fuel_kg),
                             number(r.model_ah_throughput), number(r.model_soc_drop), number(r.plant_soc_drop),
                             number(r.plan_lambda0), number(r.lambda_star)]
                            + ([number(getattr(r.ledger, name)) for name in EnergyLedger.__dataclass_fields__]
                               + [number(r.ledger.engine_efficiency)] if r.ledger is not None
                               else [''] * (len(EnergyLedger.__dataclass_fields__) + 1)))


# fig_soc.png: one colour and line style per strategy (the paper's laws solid, the calibrated
# ones dashed in their plan's colour, the preview thick, CDCS and the yardsticks their own)
SOC_STYLES = {'soc_ref_detailed': ('C0', '-', 0.9), 'soc_ref_simplified': ('C1', '-', 0.9),
              'cost_to_go': ('C2', '-', 0.9), 'cost_to_go_pi': ('C4', '-', 0.9), 'soc_ref_replan': ('C5', '-', 0.9),
              'soc_ref_detailed_cal': ('C0', '--', 1.1), 'soc_ref_simplified_cal': ('C1', '--', 1.1),
              'cost_to_go_cal': ('C2', '--', 1.1), 'cost_to_go_expected_cal': ('C8', '--', 1.1),
              'soc_ref_detailed_preview': ('C6', '-', 1.8), 'cdcs': ('C3', ':', 1.4),
              ORACLE: ('C7', '-.', 1.1), BOUND_REPLAY: ('0.35', ':', 1.1), BOUND: ('k', '--', 1.4)}


def plot_figures(out_dir, runs):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    def finish(fig, ax, path, legend_size, **labels):
        ax.set(**labels)
        if ax.get_legend_handles_labels()[0]:             # a folder of runs without traces has no lines
            ax.legend(fontsize=legend_size)
        fig.tight_layout()
        try:
            write_atomically(path, lambda temporary: fig.savefig(temporary, dpi=110, format='png'))
        finally:
            plt.close(fig)

    trips = sorted({r.trip for r in runs if r.trace})
    fig, ax = plt.subplots(figsize=(11, 4))
    for trip in trips:
        run = next(r for r in runs if r.trip == trip and r.trace)
        ax.plot(run.trace['time'] / 60, run.trace['reference_kmh'], lw=0.8, label=trip)
    finish(fig, ax, out_dir / 'fig_speed.png', 7, xlabel='time [min]', ylabel='speed [km/h]',
           title='validation trips: speed profiles (the replayed logs)')

    fig, ax = plt.subplots(figsize=(11, 4))
    for k, strategy in enumerate(('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'soc_ref_detailed_cal',
                                  'soc_ref_simplified_cal', 'cost_to_go_cal')):
        run = next((r for r in runs if r.strategy == strategy and r.reference), None)
        if run is not None and len(run.reference['soc']):
            ax.plot(run.reference['position_km'][:len(run.reference['soc'])], run.reference['soc'],
                    color=f'C{k % 3}', ls='--' if k >= 3 else '-',
                    label={'cost_to_go': 'DP optimal trajectory'}.get(strategy, STRATEGY_LABELS[strategy]))
    finish(fig, ax, out_dir / 'fig_soc_reference.png', 8, xlabel='distance [km]', ylabel='SoC',
           title="SoC references of the plans (dashed: what the calibrated laws pull to)")

    soc_trips = sorted({r.trip for r in runs if r.trace})
    fig, axes = plt.subplots(max(1, len(soc_trips)), 1, figsize=(11, 1.0 + 3.0 * max(1, len(soc_trips))), squeeze=False)
    for ax, trip in zip(axes[:, 0], soc_trips):
        for strategy in TABLE_ORDER:
            for run in (r for r in runs if r.strategy == strategy and r.trip == trip and r.trace):
                colour, style, width = SOC_STYLES.get(strategy, ('C9', '-', 0.9))
                ax.plot(run.trace['position_km'], run.trace['soc'], color=colour, ls=style, lw=width, alpha=0.85,
                        label=STRATEGY_LABELS[strategy])
        ax.set_title(f'{trip}: simulated SoC per strategy', fontsize=9)
        ax.set_ylabel('SoC')
    axes[-1, 0].set_xlabel('distance [km]')
    finish(fig, axes[0, 0], out_dir / 'fig_soc.png', 7)       # the legend on the first panel
    plot_ledger(out_dir, runs, finish, plt)


def plot_ledger(out_dir, runs, finish, plt):
    """fig_ledger.png: one stacked bar per strategy, the fuel by what the engine did (kg)
    and beside it the drivetrain's losses (MJ), summed over the trips every ledgered row has."""
    strategies = [s for s in TABLE_ORDER if any(r.strategy == s and r.ledger is not None for r in runs)]
    trips = sorted(set.intersection(*[{r.trip for r in runs if r.strategy == s and r.ledger is not None}
                                      for s in strategies])) if strategies else []
    totals = [(s, ledger_totals(runs, s, trips)) for s in strategies]
    totals = [(s, t) for s, t in totals if t is not None]
    if not totals:
        return
    fig, (fuel_ax, loss_ax) = plt.subplots(1, 2, figsize=(13, 5))
    labels = [STRATEGY_LABELS.get(s, s) for s, _ in totals]
    positions = np.arange(len(totals))
    for ax, parts, scale in ((fuel_ax, [(h, (n,)) for h, n in FUEL_MODES], FUEL_LHV_J_PER_KG), (loss_ax, LOSSES, 1e6)):
        bottom = np.zeros(len(totals))
        for heading, names in parts:
            values = np.array([sum(getattr(t, name) for name in names) / scale for _, t in totals])
            ax.barh(positions, values, left=bottom, label=heading)
            bottom += values
        ax.set_yticks(positions, labels if ax is fuel_ax else [''] * len(labels), fontsize=7)
        ax.invert_yaxis()
    loss_ax.set(xlabel='MJ', title='drivetrain losses')
    loss_ax.legend(fontsize=7)
    finish(fig, fuel_ax, out_dir / 'fig_ledger.png', 7, xlabel='fuel kg',
           title=f"where the fuel went ({len(trips)} trips)")


MANIFEST = 'runs.yaml'


def write_manifest(out_dir, route_id, specs, synthetic=False):
    """What the comparison set out to run (the report lists what never ran)."""
    entries = [{'name': spec.name, 'strategy': spec.strategy, 'trip': Path(spec.trip_bag).name} for spec in specs]
    (Path(out_dir) / MANIFEST).write_text(yaml.safe_dump({'route_id': route_id, 'synthetic': bool(synthetic),
                                                          'runs': entries}, sort_keys=False))


def read_manifest(out_dir):
    path = Path(out_dir) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
        return data['route_id'], [entry['name'] for entry in data['runs']], bool(data.get('synthetic', False))
    except (yaml.YAMLError, KeyError, TypeError) as error:
        raise InputError(path, 'runs', str(path), f"not a run manifest ({type(error).__name__}: {error})") from None


def report(out_dir, capacity_ah=None, scenario='', yardsticks_ready=None):
    """The report of a commute folder (report.md, report.csv, figures); returns (text, runs,
    table). ``yardsticks_ready``: called after the run bags are read and before the bounds
    and oracles are (commute's yardsticks may still be computing meanwhile)."""
    runs_dir = Path(out_dir) / 'runs'
    # a hidden folder is a bag still being written (or left by a killed writer), not a run
    bags = sorted(p for p in runs_dir.iterdir() if (p / 'metadata.yaml').is_file() and not p.name.startswith('.')) \
        if runs_dir.is_dir() else []
    if not bags:
        raise InputError(out_dir, 'runs', str(runs_dir), 'no run bags to report on')
    from concurrent.futures import ThreadPoolExecutor

    # one bag per thread: the reading and the model's arrays are numpy, which lets go of the GIL
    with ThreadPoolExecutor(max_workers=max(1, min(len(bags), os.cpu_count() or 1))) as pool:
        runs = list(pool.map(lambda bag: read_run(bag, capacity_ah), bags))
    manifest = read_manifest(out_dir)
    routes = sorted({r.route_id for r in runs if r.route_id} | ({manifest[0]} if manifest else set()))
    if len(routes) > 1:
        by_route = {route: [r.name for r in runs if r.route_id == route] for route in routes}
        raise InputError(runs_dir, 'route_id', routes, f"runs of different routes cannot share one table: {by_route}")
    never_ran = [name for name in manifest[1] if name not in {r.name for r in runs}] if manifest else []
    if yardsticks_ready is not None:
        yardsticks_ready()
    bounds, bounds_missing = read_bounds(out_dir, runs[0].capacity_ah)
    bounds += read_oracles(out_dir, runs[0].capacity_ah) + read_bound_replays(out_dir, runs[0].capacity_ah)
    kg_per_soc = charge_balance(runs + bounds)
    trips, excluded = headline_trips(runs)
    table = summarise(runs + bounds, trips)
    synthetic = bool(manifest and manifest[2])
    text = write_report(out_dir, runs + bounds, table, excluded, kg_per_soc,
                        scenario or (manifest[0] if manifest else ''), never_ran, synthetic, bounds_missing)
    return text, runs, table
