"""The hindsight bound as the comparison computes it, and its replay in the plant.

The bound (phev_planner.hindsight, the DP of Sec. 3.2 on the trip as driven, costed with
the plant's physics) is computed on the plant's own gear schedule
(phev_plant_sim.replay.gear_schedule): no controller in the plant chooses its gear, so a
bound on free gears claims a saving none can reach. Its decisions are then driven through
the plant at 100 Hz (phev_plant_sim.replay): a bound that holds and is tight sits just
below its own replay.
"""

import multiprocessing
import os
import threading
import time
from dataclasses import asdict, replace
from pathlib import Path

from phev_core.cache import ENTRY_FILE, Cache, bag_fingerprint, fingerprint
from phev_core.errors import InputError, WriteError
from phev_core.output import write_atomically
from phev_core.processes import worker_initializer
from phev_plant_sim.plant import PlantConfig


def plant_bound(model, trip, initial_soc, final_soc, config=None):
    """The hindsight bound of ``trip`` on the plant's gear schedule (``config`` the plant's,
    default PlantConfig at ``initial_soc``)."""
    from phev_plant_sim.replay import gear_schedule
    from phev_planner.hindsight import hindsight_bound

    config = config or PlantConfig(initial_soc=initial_soc)
    return hindsight_bound(model, trip, initial_soc, final_soc,
                           gear_schedule=gear_schedule(model.vehicle, trip, config))


def replay_bound(vehicle, trip, bound, config):
    """The bound's decisions driven through the plant at 100 Hz (phev_plant_sim.replay):
    the figures of a run and its energy ledger, as a dict (the bound_replay JSON)."""
    from phev_plant_sim.plant import simulate
    from phev_plant_sim.replay import ReplayController

    started = time.perf_counter()
    controller = ReplayController(vehicle, bound.engine_on, bound.engine_torque, bound.inverter_idle, bound.stage_s)
    result = simulate(vehicle, trip, controller, config)
    return {'trip': bound.trip, 'fuel_kg': result.fuel_kg, 'final_soc': result.final_soc,
            'final_soc_target': bound.final_soc_target, 'ah_throughput': result.ah_throughput,
            'mean_c_rate': result.mean_c_rate, 'engine_starts': result.engine_starts, 'cost_eur': result.cost_eur,
            'speed_rms_kmh': result.speed_rms_error_mps * 3.6, 'shortfall_steps': result.shortfall_steps,
            'bound_fuel_kg': bound.fuel_kg, 'bound_final_soc': bound.final_soc, 'gears': bound.gears,
            'seconds': time.perf_counter() - started, 'energy': asdict(result.energy)}


BOUNDS_DIR = 'bounds'
ORACLE_DIR = 'oracle'
BOUND_REPLAY_DIR = 'bound_replay'
YARDSTICK_KIND = 'yardsticks'


def yardstick_files(name):
    """The files and folders one trip's yardsticks write, relative to the output folder."""
    return (f"{BOUNDS_DIR}/{name}.json", f"{BOUNDS_DIR}/{name}.error", f"{BOUNDS_DIR}/{name}",
            f"{ORACLE_DIR}/{name}.json", f"{BOUND_REPLAY_DIR}/{name}.json")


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
    from phev_comparison.library_engine import drive
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig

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
        reason = str(error)
        write_atomically(Path(out_path).with_suffix('.error'), lambda path: path.write_text(reason + '\n'))
        return None, reason, oracle, None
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
    both files at once; the SoC panel of phev_bringup's Foxglove layout plots both)."""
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
                   library='phev_comparison hindsight bound') as writer:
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

    def __init__(self, scenario, trips, out_dir, log=print, vehicle='', max_duration_s=0.0, jobs=2, cache=None):
        from concurrent.futures import ProcessPoolExecutor

        from phev_core.vehicle import default_vehicle_path, load_vehicle

        self.out_dir = Path(out_dir)
        folder = self.out_dir / BOUNDS_DIR
        folder.mkdir(parents=True, exist_ok=True)
        self.cache = cache or Cache(None)
        self.started, self.total, self.done, self.log = time.monotonic(), len(trips), 0, log
        self.lock = threading.Lock()
        vehicle_data = fingerprint(load_vehicle(vehicle or default_vehicle_path())) if self.cache.enabled else None
        keys = {trip: self.cache.key(YARDSTICK_KIND, {
            'trip': bag_fingerprint(trip), 'name': Path(trip).name, 'initial_soc': scenario.initial_soc,
            'final_soc': scenario.final_soc, 'vehicle': vehicle_data, 'max_duration_s': float(max_duration_s)})
            for trip in trips} if self.cache.enabled else dict.fromkeys(trips)
        hits = {trip: self.cache.lookup(YARDSTICK_KIND, keys[trip]) for trip in trips}
        missing = [trip for trip in trips if not hits[trip]]
        log(f"hindsight bounds and constant-lambda oracles: {len(trips)} trips"
            + (f", {len(trips) - len(missing)} from the cache" if len(missing) < len(trips) else '')
            + (f", {jobs} at a time" if missing else ''))
        for trip in trips:
            if hits[trip]:
                entry_folder, entry = hits[trip]
                self.cache.restore(entry_folder, {name: name for name in entry['files'] if name != ENTRY_FILE},
                                   self.out_dir)
                self.done += 1
                for line in entry['log']:
                    log(f"{line} [cached]")
        threads = max(1, (os.cpu_count() or 1) // max(1, min(jobs, len(missing))))     # the cores shared out
        # the workers leave Ctrl-C (SIGINT goes to the whole process group) to the parent,
        # which ends them (``cancel``): no worker traceback on the user's terminal
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context('spawn'),
                                        initializer=worker_initializer)
        self.futures = []
        for trip in missing:
            future = self.pool.submit(_bound_job, str(trip), scenario.initial_soc, scenario.final_soc, vehicle,
                                      max_duration_s, str(folder / f"{Path(trip).name}.json"), threads)
            future.add_done_callback(lambda done, name=Path(trip).name, key=keys[trip]: self._finished(name, done, key))
            self.futures.append(future)

    def _finished(self, name, future, key):
        if future.cancelled() or future.exception() is not None:
            return                                  # wait() raises it
        bound, reason, oracle, replay = future.result()
        lines = [f"  constant-lambda oracle {name}: lambda* {oracle.lambda_star:.3f} EUR per unit SoC, fuel "
                 f"{oracle.fuel_kg:.3f} kg, final SoC {oracle.final_soc:.4f}"
                 f"{'' if oracle.within_tolerance else ' (no constant lambda lands within 0.002 of x_f)'} "
                 f"({oracle.runs} runs, {oracle.seconds:.1f} s)"]
        if bound is None:
            lines.append(f"  hindsight bound {name}: none ({reason})")
        else:
            lines.append(f"  hindsight bound {name}: {bound.stages} stages of 1 s, fuel {bound.fuel_kg:.3f} kg, "
                         f"{bound.ah_throughput:.1f} Ah, final SoC {bound.final_soc:.3f} ({bound.solve_time_s:.1f} s)")
            lines.append(f"  the bound replayed in the plant {name}: fuel {replay['fuel_kg']:.3f} kg, final SoC "
                         f"{replay['final_soc']:.3f}, {replay['ah_throughput']:.1f} Ah ({replay['seconds']:.1f} s)")
        with self.lock:
            self.done += 1
            for line in lines:
                self.log(line)
            self.log(f"  {self.done} of {self.total} yardsticks, {time.monotonic() - self.started:.0f} s")
        files = {relative: self.out_dir / relative for relative in yardstick_files(name)
                 if (self.out_dir / relative).exists()}
        self.cache.store(YARDSTICK_KIND, key, files, description={'trip': name}, log_lines=lines)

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
