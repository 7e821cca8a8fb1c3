"""Ray for the fleet commands: a local instance by default (``--cpus`` of this machine),
an existing cluster with ``--address`` (``ray start --head`` there, ``--address HOST:6379``
here). One task per item; an exception inside a task becomes a failed row with its
reason (never fatal to the others); a task whose worker dies is retried by Ray
(``max_retries``) and recorded as failed with Ray's reason if it keeps dying. Progress:
one line per completion on stderr with the rate and the ETA.
"""

import os
import sys
import time
import traceback
from phev_core.arguments import positive_int


def add_ray_arguments(parser):
    parser.add_argument('--address', default=None,
                        help="Ray cluster to join (e.g. HOST:6379 after `ray start --head` there); default: a local "
                             "instance")
    parser.add_argument('--cpus', type=positive_int, default=None, help='CPUs of the local instance (default: all)')
    parser.add_argument('--retries', type=int, default=2,
                        help='retries of a task whose worker died (default %(default)s)')


def start_ray(args):
    import ray

    os.environ.setdefault('RAY_AUTH_MODE', 'disabled')        # a local, private instance
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    return ray


def vehicle_model():
    """The Table 1 vehicle's quasi-static model, fitted once per worker process and shared
    by every task the worker runs (plans and evaluations): the library engine's."""
    from phev_comparison.library_engine import vehicle_model as fitted

    return fitted()


def guarded(function):
    """The task body: ``function(item)`` -> row dict, or a failed row with the reason."""
    def task(item):
        start = time.perf_counter()
        try:
            row = function(item)
            row.setdefault('status', 'ok')
        except Exception as error:          # recorded, never fatal to the other tasks
            row = dict(item.get('row', {}), status='failed', reason=f"{type(error).__name__}: {error}",
                       detail=traceback.format_exc(limit=3))
        row['task_seconds'] = time.perf_counter() - start
        return row
    return task


def longest_first(items, size):
    """The items in decreasing ``size(item)`` (a proxy of the task's cost, e.g. the route's
    length): the long tasks start first, so the last ones to finish are short and the
    workers stay busy to the end (longest-processing-time-first scheduling)."""
    return sorted(items, key=size, reverse=True)


def run_on_ray(args, function, items, label):
    """Start Ray (``start_ray``), run the tasks (``run_tasks``), shut it down; the rows.
    SIGTERM stops it as Ctrl-C does: ray.init puts a handler of its own on SIGTERM (a stack
    dump, then the process dies without shutting Ray down), so the command's goes back."""
    from phev_core.processes import TerminatedAsInterrupt

    ray = start_ray(args)
    try:
        with TerminatedAsInterrupt():
            return run_tasks(ray, function, items, label, args.retries)
    finally:
        ray.shutdown()


def run_tasks(ray, function, items, label, retries=2, log=None):
    """Run ``function`` on every item (dicts with a 'row' of identifying fields) as Ray
    tasks; returns the rows in completion order."""
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    remote = ray.remote(max_retries=retries)(guarded(function))
    pending = {remote.remote(item): item for item in items}
    rows, start, total = [], time.monotonic(), len(pending)
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        item = pending.pop(done[0])
        try:
            row = ray.get(done[0])
        except Exception as error:          # the worker died more often than the retries
            row = dict(item.get('row', {}), status='failed', reason=f"task lost: {type(error).__name__}: {error}")
        rows.append(row)
        elapsed = time.monotonic() - start
        rate = len(rows) / elapsed if elapsed > 0 else 0.0
        eta = (total - len(rows)) / rate if rate > 0 else float('nan')
        log(f"{label}: {len(rows)}/{total} ({rate:.2f}/s, ETA {eta:.0f} s) "
            f"{' '.join(str(v) for v in item.get('row', {}).values())} {row['status']}"
            + (f": {row.get('reason')}" if row['status'] != 'ok' else ''))
    return rows
