"""The commute comparison (paper Sec. 5): plans from the training trips, then every
validation trip driven with every strategy by the real nodes over real topics.

One run = planner node (serving a precomputed plan bag), ECMS node, plant node in
lockstep and the recorder, composed in one process on one executor (like a component
container). Runs are independent processes, ``jobs`` at a time (both cores by default).
A run that fails is reported and the others go on.

Strategies (the paper's Table 3 rows):
  soc_ref_detailed    SoC reference from the detailed convex model (Eqs. 20-21)
  soc_ref_simplified  SoC reference from the simplified convex model
  cost_to_go          dJ/dx from the DP cost-to-go (Eq. 22)
  cost_to_go_pi       dJ/dx plus a PI on the DP's own optimal SoC trajectory
  cdcs                charge depleting / charge sustaining (Eq. 23), lambda0 of the detailed plan
and the laws of the plans calibrated on the training trips (``*_cal``; cost_to_go_expected_cal
follows the DP over the training trips' demands, on request only).

Each is a RunStrategy (law from phev_ecms's LAWS, plan method from phev_core's
PLAN_METHODS); tests/test_registries.py holds the table against both registries.
"""

import multiprocessing
import os
import queue as queue_module
import threading
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

from phev_core.errors import InputError, WriteError
from phev_core.output import write_atomically


@dataclass(frozen=True)
class RunStrategy:
    """A row of the comparison: an equivalence-factor law (phev_ecms LAWS) following a plan
    of one planner method (phev_core PLAN_METHODS), with its label in the report."""

    name: str
    law: str
    plan_method: str
    label: str


# In the report's order.
RUN_STRATEGIES = {s.name: s for s in (
    RunStrategy('soc_ref_detailed', 'soc_reference', 'detailed', 'SoC-ref detailed'),
    RunStrategy('soc_ref_simplified', 'soc_reference', 'simplified', 'SoC-ref simplified'),
    # the disturbance experiment (Sec. 6): SoC reference re-planned through
    # /phev/planner/compute_plan from the state at the end of the traffic jam
    RunStrategy('soc_ref_replan', 'soc_reference', 'detailed', 'SoC-ref re-planned after the jam'),
    RunStrategy('cost_to_go', 'cost_to_go', 'dp', 'DP cost-to-go'),
    RunStrategy('cost_to_go_pi', 'cost_to_go_pi', 'dp', 'DP cost-to-go + PI on its trajectory'),
    # the plans calibrated in closed loop on the training trips (phev_bringup.calibration)
    RunStrategy('soc_ref_detailed_cal', 'soc_reference_calibrated', 'detailed', 'SoC-ref detailed, calibrated'),
    RunStrategy('soc_ref_simplified_cal', 'soc_reference_calibrated', 'simplified', 'SoC-ref simplified, calibrated'),
    RunStrategy('cost_to_go_cal', 'cost_to_go_calibrated', 'dp', 'DP cost-to-go, calibrated'),
    # the same law on the DP over the training trips' demands (Sec. 6; not in the default set)
    RunStrategy('cost_to_go_expected_cal', 'cost_to_go_calibrated', 'dp_expected',
                'DP expected cost-to-go, calibrated'),
    RunStrategy('cdcs', 'cdcs', 'detailed', 'CDCS'),     # lambda0 and x_f of the detailed plan
)}
TABLE3_STRATEGIES = ('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'cost_to_go_pi', 'soc_ref_detailed_cal',
                     'soc_ref_simplified_cal', 'cost_to_go_cal', 'cdcs')
DISTURBANCE_STRATEGIES = ('soc_ref_detailed', 'soc_ref_replan', 'cost_to_go')


def shared_parameters():
    """Node parameters from config/commute.yaml (shared with the launch file)."""
    import yaml
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory('phev_bringup')) / 'config' / 'commute.yaml'
    data = yaml.safe_load(path.read_text())
    return {node: values.get('ros__parameters', {}) for node, values in data.items()}


@dataclass(frozen=True)
class RunSpec:
    name: str
    strategy: str
    trip_bag: str
    plan_bag: str
    out_dir: str
    initial_soc: float
    max_duration_s: float = 0.0
    kp: float = None          # None: from config/commute.yaml
    ki: float = None
    domain_id: int = None     # ROS domain of the run (set by run_all: runs must not hear each other)
    disturbance: tuple = None  # (position m, duration s, extra aux W): a traffic jam
    final_soc: float = 0.30
    vehicle: str = ''         # vehicle YAML ('' = phev_core's Table 1 vehicle)


DOMAIN_RANGE = range(30, 100)


def claim_domain(preferred=None):
    """A ROS domain no other run on this machine is using, held by an exclusive file lock
    until this process exits (two commute invocations at once must not hear each other:
    lockstep over a shared domain would mix their plants and controllers)."""
    import fcntl
    import tempfile

    candidates = ([preferred] if preferred is not None else []) + [d for d in DOMAIN_RANGE if d != preferred]
    for domain in candidates:
        handle = open(Path(tempfile.gettempdir()) / f'phev_ros_domain_{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held_locks.append(handle)
        return domain
    raise RuntimeError(f'no free ROS domain in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}')


_held_locks = []


def run_one(spec, progress=None):
    """Compose the nodes for one run, drive the trip in lockstep, close the bag. SIGINT
    and SIGTERM (any number, at any time) stop the trip and still close the bag."""
    from phev_core.node_support import StopSignals

    with StopSignals() as stop:
        return _run_one(spec, progress, stop)


def _run_one(spec, progress, stop):
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.clock import Clock, ClockType
    from rclpy.signals import SignalHandlerOptions

    from phev_bringup.recorder import RecorderNode
    from phev_ecms.ecms_node import EcmsNode
    from phev_planner.planner_node import PlannerNode
    from phev_core.node_support import make_executor
    from phev_plant_sim.plant import LEDGER_KEY, ledger_text
    from phev_plant_sim.plant_node import PlantNode

    law = RUN_STRATEGIES[spec.strategy].law
    shared = shared_parameters()
    ecms_parameters = {**shared.get('ecms', {}), 'strategy': law, 'vehicle': spec.vehicle, 'command_subscribers': 2}
    if spec.kp is not None:
        ecms_parameters['kp'] = spec.kp
    if spec.ki is not None:
        ecms_parameters['ki'] = spec.ki
    plant_parameters = {**shared.get('plant', {}), 'trip_bag': spec.trip_bag, 'initial_soc': spec.initial_soc,
                        'vehicle': spec.vehicle,
                        'max_duration_s': float(spec.max_duration_s), 'mode': 'lockstep', 'state_subscribers': 2}
    if spec.disturbance is not None:
        position, duration, aux = spec.disturbance
        plant_parameters.update(standstill_position_m=float(position), standstill_duration_s=float(duration),
                                standstill_aux_power_w=float(aux))
    overrides = lambda values: [Parameter(name, value=value) for name, value in values.items()]
    sim_time = Parameter('use_sim_time', value=True)
    context = rclpy.Context()
    domain = claim_domain(spec.domain_id)
    # SIGINT/SIGTERM (StopSignals): the spin returns between callbacks and the bag is
    # closed below, never cut in the middle of a write
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    recorder = None
    try:
        executor = make_executor(context)
        recorder = RecorderNode(context=context, custom_data={**run_custom_data(spec), 'phev.engine': 'ros'},
            parameter_overrides=[Parameter('out', value=spec.out_dir), Parameter('stop_on_trip_finished', value=False),
                                 sim_time])
        nodes.append(recorder)
        executor.add_node(recorder)
        planner = PlannerNode(context=context, parameter_overrides=[Parameter('plan_file', value=spec.plan_bag),
                                                                    Parameter('vehicle', value=spec.vehicle),
                                                                    sim_time])
        nodes.append(planner)
        executor.add_node(planner)
        for _ in range(10):
            executor.spin_once(timeout_sec=0.02)
        # the ECMS works on the states' stamps and needs no clock: no /clock subscription per step
        ecms = EcmsNode(context=context, parameter_overrides=overrides(ecms_parameters))
        plant = PlantNode(context=context, parameter_overrides=overrides(plant_parameters))
        nodes += [ecms, plant]
        executor.add_node(ecms)
        executor.add_node(plant)
        if plant.jam is not None:
            recorder.bag.custom_data.update(jam_custom_data(plant.jam))
            if spec.strategy == 'soc_ref_replan':
                replanner = make_replanner(context, plant.jam[1], spec.final_soc, progress)
                nodes.append(replanner)
                executor.add_node(replanner)
        steps, start = plant.plant.steps, time.monotonic()
        quarter = [0.25]

        def report_progress():
            if progress and plant.plant.k >= quarter[0] * steps:
                progress(f"{spec.name}: {quarter[0]:.0%} ({plant.plant.k / 100:.0f} s simulated, "
                         f"{time.monotonic() - start:.1f} s)")
                quarter[0] += 0.25
        watcher = rclpy.create_node('progress', context=context)
        watcher.create_timer(1.0, report_progress, clock=Clock(clock_type=ClockType.STEADY_TIME))
        nodes.append(watcher)
        executor.add_node(watcher)
        plant.run_to_end(executor, stop=stop)
        if not plant.done:
            raise RuntimeError(f"interrupted at step {plant.plant.k} of {steps}; the bag is closed up to there")
        recorder.bag.custom_data[LEDGER_KEY] = ledger_text(plant.plant.ledger)     # as the library engine
        for _ in range(50):                     # let the recorder take the last messages
            executor.spin_once(timeout_sec=0.01)
        executor.shutdown()
        return plant.plant.result(), time.monotonic() - start
    finally:
        if recorder is not None:
            recorder.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def run_custom_data(spec):
    """The custom data of a run bag (what the report reads back: run, strategy, inputs)."""
    relative = lambda path: os.path.relpath(path, spec.out_dir) if path else ''
    return {'phev.run': spec.name, 'phev.strategy': spec.strategy, 'phev.trip_bag': relative(spec.trip_bag),
            'phev.plan_bag': relative(spec.plan_bag), 'phev.initial_soc': str(spec.initial_soc),
            'phev.vehicle': relative(spec.vehicle)}


def jam_custom_data(jam):
    """The custom data of a run bag with a traffic jam (start s, end s, position m)."""
    return {'phev.jam_start_s': f'{jam[0]:.3f}', 'phev.jam_end_s': f'{jam[1]:.3f}',
            'phev.jam_position_m': f'{jam[2]:.1f}'}


def make_replanner(context, after_s, final_soc, log=None):
    """A node that asks the planner, once, to re-plan the detailed SoC reference from the
    first state after ``after_s`` (the end of the traffic jam)."""
    import rclpy

    from phev_core import topics
    from phev_msgs.msg import DischargePlan, PlantState
    from phev_msgs.srv import ComputePlan

    node = rclpy.create_node('replanner', context=context)
    client = node.create_client(ComputePlan, topics.COMPUTE_PLAN_SERVICE)
    asked = [False]

    def on_state(msg):
        if asked[0] or msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 < after_s:
            return
        asked[0] = True
        request = ComputePlan.Request(method=DischargePlan.METHOD_CONVEX_DETAILED, position_m=msg.position_m,
                                      soc=msg.soc, final_soc=final_soc)
        future = client.call_async(request)
        if log:
            future.add_done_callback(lambda f: log(f"re-plan after the jam: {f.result().message}"))
    node.create_subscription(PlantState, topics.STATE.name, on_state, topics.STATE.qos_profile())
    return node


def die_with_parent():
    """Linux: SIGTERM this process when its parent dies, even by SIGKILL (a commute's
    worker then closes its bag like on any SIGTERM; a node a test started does not outlive
    the test run to answer the next run's plant on the same domain)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)     # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(spec, queue):
    die_with_parent()
    try:
        result, wall = run_one(spec, progress=lambda text: queue.put(('progress', text)))
        queue.put(('done', spec.name, f"fuel {result.fuel_kg:.3f} kg, final SoC {result.final_soc:.3f}, "
                                      f"{result.duration_s:.0f} s in {wall:.1f} s ({result.duration_s / wall:.0f}x)"))
    except BaseException as error:     # the run fails, the comparison goes on
        queue.put(('failed', spec.name, f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=3)}"))


def run_all(specs, jobs=2, log=print, domain_base=None):
    """Run every spec in its own process, ``jobs`` at a time; returns {name: error or None}.

    Runs at the same time share a machine, so each gets a ROS domain of its own: the
    preferred one is ``domain_base`` + slot (default from PHEV_RUN_DOMAIN_BASE or 50),
    and ``claim_domain`` moves to a free one if another run on the machine holds it.
    """
    import signal

    if jobs < 1:
        raise ValueError(f'jobs = {jobs}: at least one run at a time')
    if domain_base is None:
        domain_base = int(os.environ.get('PHEV_RUN_DOMAIN_BASE', '50'))
    context = multiprocessing.get_context('spawn')
    queue = context.Queue()
    pending, running, outcome, slots = list(specs), {}, {}, {}

    def interrupted(signum, frame):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, interrupted)
    try:
        _run_queue(pending, running, outcome, slots, jobs, domain_base, context, queue, log)
    except KeyboardInterrupt:
        # SIGINT or SIGTERM: every running worker closes its bag (its StopSignals take the SIGTERM)
        log(f"interrupted: stopping {len(running)} running run(s); their bags are closed where they stopped")
        for process in running.values():
            if process.is_alive():
                os.kill(process.pid, signal.SIGTERM)
        for name, process in running.items():
            process.join(timeout=20.0)
            if process.is_alive():
                process.kill()
            outcome[name] = 'interrupted'
        for spec in pending:
            outcome[spec.name] = 'not started (interrupted)'
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    return outcome


def _run_queue(pending, running, outcome, slots, jobs, domain_base, context, queue, log):
    total, started = len(pending) + len(running), time.monotonic()
    while pending or running:
        while pending and len(running) < jobs:
            slot = min(set(range(jobs)) - set(slots.values()))
            spec = replace(pending.pop(0), domain_id=domain_base + slot)
            slots[spec.name] = slot
            process = context.Process(target=_worker, args=(spec, queue), name=spec.name)
            process.start()
            running[spec.name] = process
            log(f"started {spec.name}")
        try:
            kind, *rest = queue.get(timeout=1.0)
        except queue_module.Empty:
            # a worker that died without a word (killed): its run failed, the others go on
            for name, process in list(running.items()):
                if not process.is_alive() and process.exitcode is not None:
                    running.pop(name)
                    slots.pop(name)
                    outcome[name] = f'the run process died (exit code {process.exitcode})'
                    log(f"FAILED {name}: {outcome[name]}")
            continue
        if kind == 'progress':
            log(f"  {rest[0]}")
            continue
        name, text = rest
        running.pop(name).join()
        slots.pop(name)
        outcome[name] = None if kind == 'done' else text
        done, elapsed = len(outcome), time.monotonic() - started
        log(f"{'finished' if kind == 'done' else 'FAILED'} {name}: {text} [{done} of {total} runs done, "
            f"{elapsed:.0f} s elapsed, about {elapsed / done * (total - done):.0f} s to go]")


def plan_scenario(scenario_path, out_dir, log=print, vehicle='', calibrate=True, jobs=2, methods=None):
    """A plan of every planner method (or of ``methods``) for a scenario into
    out_dir/plans/<method>, calibrated in closed loop on the scenario's training trips
    (phev_bringup.calibration; its grid and scores in plans/<method>_calibration.csv):
    every plan, or the methods in ``calibrate`` when it is a set, none when False; returns
    the scenario and the paths."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_planner.methods import PLANNER_METHODS, compute_plan
    from phev_planner.scenario_route import fit_scenario_route
    from phev_bringup.calibration import (CalibrationSettings, calibrate_plan, calibration_line, hindsight_line,
                                          hindsight_reference, uses_hindsight, write_calibration_scores)

    model = fit_quasi_static_model(load_vehicle(vehicle or default_vehicle_path()))
    methods = [m for m in PLANNER_METHODS if methods is None or m in methods]
    scenario, fit = fit_scenario_route(scenario_path, per_trip='dp_expected' in methods)
    log(f"route {scenario.route_id}: {fit.model.segments} segments from {len(fit.trip_names)} training trips "
        f"(speed fit RMS {fit.speed_rms:.2f} m/s)")
    calibrated = set(methods) if calibrate is True else set(calibrate or ())
    settings = CalibrationSettings.from_config() if calibrated else None
    training = [read_trip_bag(bag) for bag in scenario.training] if calibrated else []
    hindsight = None
    if any(uses_hindsight(method, settings.reference_blend) for method in calibrated & set(methods)):
        started = time.monotonic()
        hindsight = hindsight_reference(model, fit.model, training, scenario.initial_soc, scenario.final_soc, jobs)
        log(f"  {hindsight_line(hindsight, settings.reference_blend)} ({time.monotonic() - started:.1f} s)")
    paths = {}
    for method in methods:
        plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method)
        log(f"plan {method}: predicted cost {plan.predicted_cost_eur:.3f} EUR, {plan.solve_time_s:.2f} s, "
            f"{plan.size_bytes} bytes")
        if method in calibrated:
            started = time.monotonic()
            plan, trials = calibrate_plan(model, plan, training, scenario.initial_soc, settings, jobs=jobs,
                                          hindsight=hindsight)
            log(f"  {calibration_line(plan)} ({len(trials) * len(training)} closed-loop runs, "
                f"{time.monotonic() - started:.1f} s)")
            write_calibration_scores(Path(out_dir) / 'plans' / f"{method}_calibration.csv", trials)
        plan.stamp_ns = time.time_ns()
        paths[method] = plan.save(Path(out_dir) / 'plans' / method)
    return scenario, paths


BOUNDS_DIR = 'bounds'
ORACLE_DIR = 'oracle'
BOUND_REPLAY_DIR = 'bound_replay'


def _bound_job(trip_path, initial_soc, final_soc, vehicle, max_duration_s, out_path, threads=1):
    """One trip's yardsticks (a worker process, its compiled DP on ``threads`` threads): the
    hindsight bound into ``out_path`` (or <trip>.error with the reason there is none) and
    the constant-lambda oracle into the oracle folder beside, and the bound's replay in the
    plant into the bound_replay folder. Returns (bound or None, reason, oracle, replay or None)."""
    import json

    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip import trip_segment
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_bringup.library_engine import drive
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig
    from phev_bringup.yardsticks import plant_bound, replay_bound

    model = fit_quasi_static_model(load_vehicle(vehicle or default_vehicle_path()))
    trip = trip_segment(read_trip_bag(trip_path), max_duration_s)
    name = Path(out_path).stem
    config = PlantConfig(initial_soc=initial_soc)
    oracle = constant_lambda_oracle(lambda law: drive(model, trip, law, config, record=False).result, final_soc, name)
    oracle_path = Path(out_path).parent.parent / ORACLE_DIR / f"{name}.json"
    oracle_path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(oracle_path, lambda path: path.write_text(json.dumps(oracle.as_dict())))
    try:
        bound = plant_bound(model, trip, initial_soc, final_soc, config)
    except (ValueError, InputError) as error:
        write_atomically(Path(out_path).with_suffix('.error'), lambda path: path.write_text(str(error) + '\n'))
        return None, str(error), oracle, None
    bound = replace(bound, trip=name)
    write_atomically(out_path, bound.save)
    replay = replay_bound(model.vehicle, trip, bound, config)
    replay_path = Path(out_path).parent.parent / BOUND_REPLAY_DIR / f"{name}.json"
    replay_path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(replay_path, lambda path: path.write_text(json.dumps(replay)))
    try:
        write_bound_bag(Path(out_path).with_suffix(''), bound)
    except OSError as error:
        raise WriteError(Path(out_path).with_suffix(''), 'out', name, f"the bound's bag cannot be written "
                                                                      f"({error.strerror or error})") from None
    return bound, '', oracle, replay


def write_bound_bag(bag_dir, bound):
    """The bound's SoC trajectory as a bag (phev_core.topics.HINDSIGHT_SOC, std_msgs/Float64,
    log time = sim time of the sample) to open beside a run bag of the same trip (Foxglove:
    both files at once; the SoC panel of phev_bringup's layout plots both)."""
    from phev_core import topics
    from phev_core.bag_types import typestore
    from phev_core.bag_writer import BagWriter
    from phev_planner.hindsight import TRAJECTORY_EVERY_S

    store = typestore()
    topic = topics.HINDSIGHT_SOC
    Float64 = store.types[topic.type]
    custom = {'phev.trip_name': bound.trip, 'phev.bound_fuel_kg': f'{bound.fuel_kg:.6f}',
              topics.TIME_BASE_KEY: topics.TIME_BASE_SIM}
    with BagWriter(bag_dir, {topic.absolute: (topic.type, topic.bag_qos())}, custom,
                   library='phev_bringup hindsight bound') as writer:
        for index, soc in enumerate(bound.soc):
            writer.write(topic.absolute, store.serialize_cdr(Float64(data=float(soc)), topic.type),
                         int(round(index * TRAJECTORY_EVERY_S * 1e9)))
    return bag_dir


class Yardsticks:
    """The yardsticks of every validation trip, computed in ``jobs`` worker processes
    beside whatever the caller does meanwhile (the plans and the runs: the cores stay
    busy): the hindsight bound (phev_planner.hindsight) into out_dir/bounds/<trip>.json, a
    trip whose bound cannot be computed gets <trip>.error with the reason (the report lists
    it); the constant-lambda oracle (phev_ecms.oracle) into out_dir/oracle/<trip>.json.
    Each trip is logged as it finishes; ``wait()`` returns when all have."""

    def __init__(self, scenario, trips, out_dir, log=print, vehicle='', max_duration_s=0.0, jobs=2):
        from concurrent.futures import ProcessPoolExecutor

        folder = Path(out_dir) / BOUNDS_DIR
        folder.mkdir(parents=True, exist_ok=True)
        self.started, self.total, self.done, self.log = time.monotonic(), len(trips), 0, log
        self.lock = threading.Lock()
        log(f"hindsight bounds and constant-lambda oracles: {len(trips)} trips, {jobs} at a time")
        threads = max(1, (os.cpu_count() or 1) // max(1, min(jobs, len(trips))))     # the cores shared out
        # the workers leave Ctrl-C (SIGINT goes to the whole process group) to the parent,
        # which ends them (``cancel``): no worker traceback on the user's terminal
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context('spawn'),
                                        initializer=_ignore_sigint)
        self.futures = []
        for trip in trips:
            future = self.pool.submit(_bound_job, str(trip), scenario.initial_soc, scenario.final_soc, vehicle,
                                      max_duration_s, str(folder / f"{Path(trip).name}.json"), threads)
            future.add_done_callback(lambda done, name=Path(trip).name: self._finished(name, done))
            self.futures.append(future)

    def _finished(self, name, future):
        if future.cancelled() or future.exception() is not None:
            return                                  # wait() raises it
        bound, reason, oracle, replay = future.result()
        with self.lock:
            self.done += 1
            log = self.log
            log(f"  constant-lambda oracle {name}: lambda* {oracle.lambda_star:.3f} EUR per unit SoC, fuel "
                f"{oracle.fuel_kg:.3f} kg, final SoC {oracle.final_soc:.4f}"
                f"{'' if oracle.within_tolerance else ' (no constant lambda lands within 0.002 of x_f)'} "
                f"({oracle.runs} runs, {oracle.seconds:.1f} s)")
            if bound is None:
                log(f"  hindsight bound {name}: none ({reason})")
            else:
                log(f"  hindsight bound {name}: {bound.stages} stages of 1 s, fuel {bound.fuel_kg:.3f} kg, "
                    f"{bound.ah_throughput:.1f} Ah, final SoC {bound.final_soc:.3f} ({bound.solve_time_s:.1f} s; "
                    f"{self.done} of {self.total} yardsticks, {time.monotonic() - self.started:.0f} s)")
                log(f"  the bound replayed in the plant {name}: fuel {replay['fuel_kg']:.3f} kg, final SoC "
                    f"{replay['final_soc']:.3f}, {replay['ah_throughput']:.1f} Ah ({replay['seconds']:.1f} s)")

    def wait(self):
        """Block until every trip's yardsticks are written; a worker's error is raised here."""
        try:
            for future in self.futures:
                future.result()
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def cancel(self):
        """Stop at once (interrupted or failed): the pending trips are dropped and the worker
        processes ended, so that the interpreter's exit does not wait for a running DP."""
        processes = list((getattr(self.pool, '_processes', None) or {}).values())
        manager = getattr(self.pool, '_executor_manager_thread', None)
        self.pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        # let the pool's manager thread see its workers gone and close its wake-up pipe now:
        # at the interpreter's exit, CPython 3.11 writes to that pipe without a lock and can
        # find it closed half-way ('Bad file descriptor' traceback after 'commute: interrupted')
        if manager is not None:
            manager.join(timeout=5.0)


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)

