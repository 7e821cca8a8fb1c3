"""The ROS engine of the comparison (paper Sec. 5): every validation trip driven with every
strategy by the real nodes over real topics.

One run = planner node (serving a precomputed plan bag), ECMS node, plant node in
lockstep and the recorder, composed in one process on one executor (like a component
container). Runs are independent processes, ``jobs`` at a time (both cores by default).
A run that fails is reported and the others go on. phev_comparison.library_engine runs the
same closed loop compiled and writes the same run bags.
"""

import multiprocessing
import os
import queue as queue_module
import time
import traceback
from dataclasses import replace
from pathlib import Path

from phev_comparison.run_spec import ecms_values, jam_custom_data, law_settings, run_custom_data, run_law, \
    shared_parameters
from phev_comparison.strategies import RUN_STRATEGIES
from phev_core.processes import TerminatedAsInterrupt, die_with_parent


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

    from phev_comparison.recorder import RecorderNode
    from phev_ecms.ecms_node import EcmsNode
    from phev_ecms.equivalence import LAWS, plan_refusal
    from phev_planner.planner_node import PlannerNode
    from phev_core.node_support import make_executor
    from phev_core.plan import load_plan
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import LEDGER_KEY, ledger_text
    from phev_plant_sim.plant_node import PlantNode

    strategy = RUN_STRATEGIES[spec.strategy]
    shared = shared_parameters()
    values = ecms_values(spec, shared)          # the library engine's, so the two build one law
    ecms_parameters = {**values, 'strategy': strategy.law, 'vehicle': spec.vehicle, 'command_subscribers': 2}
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
        # what the ECMS node's law prices charge from and pulls to, as the node builds it (None:
        # the node refuses the plan and answers with its flagged fallback)
        vehicle = load_vehicle(spec.vehicle or default_vehicle_path())
        plan = load_plan(spec.plan_bag, (vehicle.soc_min, vehicle.soc_max))
        law = None if plan_refusal(LAWS[strategy.law], plan) else run_law(spec, plan, law_settings(values))
        recorder = RecorderNode(context=context, custom_data={**run_custom_data(spec, law), 'phev.engine': 'ros'},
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
        failure = plant.failure()
        if failure:
            raise RuntimeError(failure)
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

    with TerminatedAsInterrupt():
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
