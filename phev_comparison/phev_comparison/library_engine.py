"""The library engine: a run of the comparison in the compiled closed loop, writing the
run bag the ROS engine's recorder writes.

The nodes in lockstep are a deterministic closed loop of the same compiled code: the
plant node steps ``plant_core.plant_step``, the ECMS node calls
``ecms_core.ecms_controller`` with the state's stamp as its time, and they exchange
float64 fields. ``drive`` runs that loop in one compiled call
(``plant_core.run_recorded``), recording what the nodes would publish: every PlantState
field of state k and the PowertrainCommand answering it. ``run_library`` turns the
record into the run bag: /phev/plan (the plan as the planner serves it, stamped and
logged at sim time 0), then per step the state and the command, stamped k x 10 ms and
logged at their stamps, with the recorder's topics, types, QoS and custom data (plus
``phev.engine: library``). tests/test_engines.py holds the two engines' messages equal
field by field.

The disturbance experiment's re-plan (``soc_ref_replan``) calls the planner's own
``compute_plan`` at the first state at or after the end of the jam, as the planner node
does for the replanner's request; the new plan is recorded on /phev/plan at that
state's time and the ECMS follows it from that state on (in the ROS engine the plan
arrives a few steps later, when the service has answered).

A run costs the loop (~1 us per step) and the bag (~1 us per step, numpy CDR and
MCAP records, phev_core.cdr_layout and phev_core.bag_writer.RowsBagWriter); ``run_all``
runs ``jobs`` of them at a time on threads (the compiled loop releases the GIL).
"""

import os
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phev_core import topics
from phev_core.errors import InputError, WriteError
from phev_core.processes import check_stopping

ENGINE_NAME = 'library'
ROWS_CHUNK_BYTES = 1 << 20
_models = {}
_models_lock = threading.Lock()


def vehicle_model(vehicle=''):
    """The planning model of a vehicle YAML, fitted once per process (the fit takes ~1 s)."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    key = str(vehicle or default_vehicle_path())
    with _models_lock:
        if key not in _models:
            _models[key] = fit_quasi_static_model(load_vehicle(key))
        return _models[key]


@dataclass
class Drive:
    """A trip driven in the compiled loop: the plant's figures, the record (row k: the
    PlantState fields of step k in plant_core.SNAPSHOT_SLOTS order, then engine on,
    engine and motor torque, lambda of the command answering it), and the law in force
    from each step on: [(first step, strategy id, plan)]."""

    result: object
    record: np.ndarray
    steps: int
    laws: list
    wall_s: float


def drive(model, trip, law, config, decision_period_s=2.0, replan=None, record=True, preview=None):
    """Drive ``trip`` with the ECMS following ``law`` (phev_ecms.equivalence), like the
    ECMS and plant nodes in lockstep. ``replan``: (time s, f(state row) -> (law, plan))
    to switch the law at the first state stamped at or after that time. ``record``
    False: the figures only (Drive.record has no rows). ``preview``: the engine decision's
    (phev_ecms.ecms_core.PreviewSettings; None: none, the paper's ECMS)."""
    from phev_ecms import ecms_core
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_plant_sim import plant_core as core
    from phev_plant_sim.plant import Plant

    check_stopping()                 # a pool of drives that is unwinding starts none more
    began = time.perf_counter()
    plant = Plant(model.vehicle, trip, config)
    ecms = ECMS(model, decision_period_s=decision_period_s, preview=preview or ecms_core.PreviewSettings())
    rows = np.zeros((plant.steps if record else 0, core.RECORD_COLUMNS))
    law.reset()                      # a law driven before starts this trip afresh
    dt_ns = int(round(config.dt * 1e9))
    laws = [(0, law.strategy_id, None)]
    stop_ns = -1 if replan is None else int(round(replan[0] * 1e9))
    while True:
        kernel, ecms_state, ecms_data, law_state, law_data = EcmsController(ecms, law).compiled()
        k = core.run_recorded(kernel, ecms_state, ecms_data, law_state, law_data, plant.state, plant.data,
                              plant.road_data, rows, core.RECORD_SLOTS, ecms_core.E_LAST_LAMBDA, dt_ns, stop_ns)
        if not (stop_ns >= 0 and k * dt_ns >= stop_ns):
            break                                   # the trip's end
        law, plan = replan[1](plant.observe())
        laws.append((k, law.strategy_id, plan))
        stop_ns = -1
    return Drive(plant.result(), rows, plant.steps, laws, time.perf_counter() - began)


def run_library(spec, shared, progress=None):
    """One RunSpec (phev_comparison.run_spec) in the library engine: its run bag in
    spec.out_dir; returns (TripResult, wall s)."""
    from phev_core.plan import load_plan
    from phev_core.scenario import route_of_trip_bag
    from phev_core.trip import trip_segment, with_jam
    from phev_core.trip_bag import read_trip_bag
    from phev_ecms.ecms import controller_settings
    from phev_ecms.equivalence import LAWS, plan_refusal, route_refusal
    from phev_plant_sim.plant import LEDGER_KEY, PlantConfig, ledger_text
    from phev_planner.node_parameters import PARAMETERS as PLANNER_PARAMETERS
    from phev_comparison.run_spec import ecms_values as run_ecms_values, jam_custom_data, law_settings, node_defaults, \
        run_custom_data, run_law
    from phev_comparison.strategies import RUN_STRATEGIES

    began = time.perf_counter()
    ecms_values = run_ecms_values(spec, shared)
    planner_values = {**node_defaults(PLANNER_PARAMETERS), **shared.get('planner', {})}
    strategy = RUN_STRATEGIES[spec.strategy]
    model = vehicle_model(spec.vehicle)
    vehicle = model.vehicle
    law_class = LAWS[strategy.law]
    plan = load_plan(spec.plan_bag, (vehicle.soc_min, vehicle.soc_max))
    refusal = plan_refusal(law_class, plan)
    if refusal is not None:
        raise InputError(spec.plan_bag, 'plan', plan.method, refusal)
    refusal = route_refusal(plan, route_of_trip_bag(spec.trip_bag))      # as the ECMS node refuses it
    if refusal is not None:
        raise InputError(spec.plan_bag, 'route_id', plan.route_id, f"{refusal} ({spec.trip_bag})")
    settings = law_settings(ecms_values)
    trip = trip_segment(read_trip_bag(spec.trip_bag), float(spec.max_duration_s))
    extra_aux, jam = None, None
    if spec.disturbance is not None:
        trip, jam, extra_aux = with_jam(trip, *spec.disturbance)
    config = PlantConfig(initial_soc=spec.initial_soc, extra_aux=extra_aux)
    replan = None
    if spec.strategy == 'soc_ref_replan' and jam is not None:
        replan = (jam[1], _replanner(model, plan, spec.final_soc, planner_values['soc_points'], law_class, settings,
                                     progress))
    period, preview = controller_settings(ecms_values.get)
    law = run_law(spec, plan, settings)
    run = drive(model, trip, law, config, period, replan, preview=preview)
    custom = {**run_custom_data(spec, law), LEDGER_KEY: ledger_text(run.result.energy)}
    if jam is not None:
        custom.update(jam_custom_data(jam))
    write_run_bag(spec.out_dir, run, plan, custom, dt=config.dt)
    if progress:
        progress(f"{spec.name}: {trip.duration_s:.0f} s simulated in {run.wall_s:.2f} s, bag written "
                 f"({time.perf_counter() - began:.2f} s in all)")
    return run.result, time.perf_counter() - began


def _replanner(model, plan, final_soc, soc_points, law_class, settings, progress):
    from phev_planner.methods import compute_plan

    def replan(state):
        started = time.perf_counter()
        new = compute_plan(model, plan.route, state.soc, final_soc, 'detailed', soc_points=soc_points,
                           start_position_m=state.position_m)
        if progress:
            progress(f"re-plan after the jam: re-planned detailed for {plan.route_id} from "
                     f"{new.route.boundaries_m[0]:.0f} m at SoC {state.soc:.3f} "
                     f"in {time.perf_counter() - started:.2f} s")
        return law_class.from_plan(new, settings), new
    return replan


def run_messages(run, dt=0.01, frame_id='base_link'):
    """The run's PlantState and PowertrainCommand messages as the plant and ECMS nodes
    publish them (phev_core.cdr_layout.EncodedRows, ``.encode`` for an array of CDR rows)
    and their stamps in ns."""
    from phev_core.cdr_layout import MessageLayout
    from phev_plant_sim import plant_core as core

    steps = run.steps
    record = run.record
    k = np.arange(steps, dtype=np.int64)
    stamps = k * int(round(dt * 1e9))
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    state_layout = MessageLayout(topics.STATE.type, {'header.frame_id': frame_id})
    fields = {}
    for column, name in enumerate(core.SNAPSHOT_SLOTS):
        values = record[:, column]
        fields[name] = values != 0.0 if name == 'engine_on' else values.astype(np.int64) \
            if name in core.FIELD_KINDS else values
    states = state_layout.rows(steps, header__stamp__sec=sec, header__stamp__nanosec=nanosec, step=k,
                                 trip_finished=k >= steps - 1, **fields)
    strategy = np.zeros(steps, np.int64)
    for first, strategy_id, _ in run.laws:
        strategy[first:] = strategy_id
    command = record[:, core.RECORD_COMMAND:]
    command_layout = MessageLayout(topics.COMMAND.type, {'header.frame_id': frame_id, 'fallback_reason': ''})
    commands = command_layout.rows(steps, header__stamp__sec=sec, header__stamp__nanosec=nanosec, step=k,
                                     engine_on=command[:, 0] != 0.0, engine_torque_reference_nm=command[:, 1],
                                     motor_torque_reference_nm=command[:, 2], equivalence_factor=command[:, 3],
                                     strategy=strategy, fallback=False)
    return states, commands, stamps



def write_run_bag(out_dir, run, plan, custom_data, dt=0.01):
    """The run bag: the plan at sim time 0, then per step the state and its command; a
    re-plan is recorded at the time of the state it was made from."""
    from phev_core.bag_writer import RowsBagWriter

    states, commands, stamps = run_messages(run, dt)
    recorded = {topic.absolute: (topic.type, topic.bag_qos()) for topic in topics.RUN_TOPICS}
    custom = {**custom_data, 'phev.engine': ENGINE_NAME, topics.TIME_BASE_KEY: topics.TIME_BASE_SIM}
    out_dir = Path(out_dir)
    if out_dir.exists():
        raise InputError(out_dir, 'out', str(out_dir), 'exists already: a run never overwrites a bag')
    # written under a temporary name and renamed once closed: a kill while it is written
    # leaves no cut bag under the run's name
    writing = out_dir.with_name(f'.{out_dir.name}.writing-{os.getpid()}')
    try:
        # a finished run goes in whole: 1 MiB chunks (mcap's own default), where a recorder's
        # small ones are about what a kill can lose; a reader then has 16x fewer chunks to walk
        writer = RowsBagWriter(writing, recorded, custom, chunk_bytes=ROWS_CHUNK_BYTES,
                               library='phev_comparison library engine', bag_name=out_dir.name)
    except OSError as error:
        raise InputError(out_dir, 'out', str(out_dir), f"cannot create the bag: {error.strerror or error}") from None
    try:
        with writer:
            plan.stamp_ns = 0
            writer.write(topics.PLAN.absolute, plan.serialize(), 0)
            bounds = [first for first, _, _ in run.laws[1:]] + [run.steps]
            begin = 0
            for index, end in enumerate(bounds):
                writer.write_rows([(topics.STATE.absolute, states[begin:end], stamps[begin:end]),
                                   (topics.COMMAND.absolute, commands[begin:end], stamps[begin:end])])
                if end < run.steps:
                    replanned = run.laws[index + 1][2]
                    replanned.stamp_ns = int(stamps[end])
                    writer.write(topics.PLAN.absolute, replanned.serialize(), int(stamps[end]))
                begin = end
        os.rename(writing, out_dir)
    except OSError as error:             # a full disk: no cut bag is left for a reader to trip on
        shutil.rmtree(writing, ignore_errors=True)
        raise WriteError(out_dir, 'out', str(out_dir), f"the run bag cannot be written ({error.strerror or error}); "
                                                       f"the partial bag is removed") from None
    except BaseException:                # interrupted: nothing half-written stays
        shutil.rmtree(writing, ignore_errors=True)
        raise
    return Path(out_dir)


def run_bag_bytes(duration_s, dt=0.01):
    """About what the run bag of a trip of ``duration_s`` takes on disk: per step one state
    and one command, each with its MCAP message record head and index entry."""
    from phev_core.bag_writer import MESSAGE_FIXED
    from phev_core.cdr_layout import MessageLayout

    per_step = sum(MessageLayout(topic.type, strings).size + 1 + 8 + MESSAGE_FIXED + 16
                   for topic, strings in ((topics.STATE, {'header.frame_id': 'base_link'}),
                                          (topics.COMMAND, {'header.frame_id': 'base_link', 'fallback_reason': ''})))
    return int((duration_s / dt + 1) * per_step) + 1_000_000          # + the plan and the metadata


def run_all(specs, jobs=2, log=print):
    """Every spec in the library engine, ``jobs`` at a time on threads of this process
    (the model fitted once, the compiled loop without the GIL); returns {name: error or
    None}. A run that fails is reported and the others go on; Ctrl-C lets the runs in
    progress finish their bags (a second or two) and starts no more."""
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    from phev_comparison.run_spec import shared_parameters

    if jobs < 1:
        raise ValueError(f'jobs = {jobs}: at least one run at a time')
    shared = shared_parameters()
    if specs:
        vehicle_model(specs[0].vehicle)          # fitted before the threads start
    outcome, total, started = {}, len(specs), time.monotonic()
    pool = ThreadPoolExecutor(max_workers=jobs)
    futures = {pool.submit(run_library, spec, shared, None): spec for spec in specs}
    try:
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for future in done:
                spec = futures[future]
                error = future.exception()
                if error is None:
                    result, wall = future.result()
                    outcome[spec.name] = None
                    text = (f"fuel {result.fuel_kg:.3f} kg, final SoC {result.final_soc:.3f}, "
                            f"{result.duration_s:.0f} s in {wall:.2f} s ({result.duration_s / wall:.0f}x)")
                else:
                    reason = str(error) if isinstance(error, InputError) else f"{type(error).__name__}: {error}"
                    outcome[spec.name] = reason
                    text = reason
                elapsed = time.monotonic() - started
                log(f"{'finished' if error is None else 'FAILED'} {spec.name}: {text} [{len(outcome)} of {total} "
                    f"runs done, {elapsed:.0f} s elapsed, "
                    f"about {elapsed / len(outcome) * (total - len(outcome)):.0f} s to go]")
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        log("interrupted: the runs in progress finish their bags, no more start")
        pool.shutdown(wait=True)
        for future, spec in futures.items():
            outcome.setdefault(spec.name, 'not started (interrupted)' if future.cancelled() else 'interrupted')
        raise
    pool.shutdown(wait=True)
    return outcome
