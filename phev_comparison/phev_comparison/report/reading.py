"""Reading a commute's results: each run bag into a RunFigures (the figures of Table 3 and
more, from its last PlantState, its plan message and the plant's energy ledger in its custom
data), and the yardsticks' files (hindsight bounds, the bound's replays, the constant-lambda
oracles) into rows like a run's. The names of the yardstick rows and the strategies'
labels live here, the lowest layer of the report."""

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from phev_comparison.run_spec import LAW_LAMBDA0_KEY, LAW_REFERENCE_KEY
from phev_comparison.strategies import RUN_STRATEGIES
from phev_comparison.yardsticks import BOUND_REPLAY_DIR, BOUNDS_DIR, ORACLE_DIR
from phev_core import topics
from phev_core.errors import InputError
from phev_core.plan import METHOD_BY_ID
from phev_core.quasi_static import energy_cost_eur
from phev_plant_sim.plant import LEDGER_KEY, EnergyLedger, ledger_from_text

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
    engine_stages: object = None   # engine on in each 1 s stage of the trip (most of its steps), bool array
    demand_stages: object = None   # the driver's mean wheel torque demand in each stage, N m (None: the bound)


ENGINE_STAGE_S = 1.0               # the bound's stage: the engine use of every run is compared in it


def stage_means(time_s, values, stage_s=ENGINE_STAGE_S):
    """The mean of ``values`` in each ``stage_s`` stage counted from the first sample."""
    index = np.floor((np.asarray(time_s) - time_s[0]) / stage_s + 1e-9).astype(int)
    return np.bincount(index, np.asarray(values, float)) / np.maximum(np.bincount(index), 1)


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
              'fuel_used_kg', 'engine_on', 'motor_speed_radps', 'gear', 'engine_torque_nm', 'motor_torque_nm',
              'wheel_torque_demand_nm')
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
        # the reference the run's law says it pulled to: its calibration's own, else the plan's
        # (what a law with none, a cost-to-go's, is shown beside)
        source = custom.get(LAW_REFERENCE_KEY, '')
        if source not in ('', 'plan', 'calibration'):
            raise InputError(metadata_path, f'custom_data.{LAW_REFERENCE_KEY}', source,
                             "expected 'plan', 'calibration' or ''")
        own = plan[0].calibration_soc_reference if source == 'calibration' else plan[0].soc_reference
        figures.reference = {'position_km': np.asarray(plan[0].segment_boundaries_m) / 1000.0,
                             'soc': np.asarray(own, float)}
    if LAW_LAMBDA0_KEY in custom:
        try:
            figures.law_lambda0 = float(custom[LAW_LAMBDA0_KEY])       # what the run's law priced charge from
        except ValueError:
            raise InputError(metadata_path, f'custom_data.{LAW_LAMBDA0_KEY}', custom[LAW_LAMBDA0_KEY],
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
    figures.engine_stages = stage_means(arrays['time'], arrays['engine_on']) > 0.5
    figures.demand_stages = stage_means(arrays['time'], arrays['wheel_torque_demand_nm'])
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
            trace={'position_km': np.asarray(b.position_km), 'soc': np.asarray(b.soc)},
            engine_stages=np.asarray(b.engine_on, bool) if b.engine_on and b.stage_s == ENGINE_STAGE_S else None))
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
    """The hindsight bound's decisions replayed in the plant (phev_comparison.yardsticks) as
    rows like a run's."""
    return _read_plant_runs(out_dir, BOUND_REPLAY_DIR, BOUND_REPLAY, 'a bound replay', lambda o: dict(
        plan_method=f"the bound's decisions ({o['gears']} gears)", capacity_ah=capacity_ah))
