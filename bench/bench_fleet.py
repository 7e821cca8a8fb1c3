"""Fleet scaling on a local Ray (phev_fleet): the plan tasks of a SYNTHETIC fleet with 1 and
2 workers (tasks per second, parallel efficiency), Ray's per-task overhead (no-op tasks
through the same runner) against the plan task's cost, memory per worker (peak RSS of each
Ray worker process while planning, and Ray's own processes), and the projection for
100 000 commuters on C cores from those figures.

No budget for these: the figures are for the README's projection.

Usage: python bench/bench_fleet.py [--quick]   (workspace sourced; RAY_AUTH_MODE=disabled is set)
"""

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402

COMMUTERS = 16
PROJECTED = 100_000


def rss_kib(pid):
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class RaySampler:
    """Peak RSS per Ray process while running, read from /proc every 0.1 s: workers
    (process title 'ray::...') and Ray's own services (gcs_server, raylet, ...)."""

    def __init__(self):
        self.workers, self.services, self._stop = {}, {}, threading.Event()
        self.busy = set()          # workers seen running a task (title not 'ray::IDLE')
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            for entry in Path('/proc').iterdir():
                if not entry.name.isdigit():
                    continue
                try:
                    command = (entry / 'cmdline').read_bytes().split(b'\0')
                except OSError:
                    continue
                title = command[0].decode(errors='replace')
                kind = self.workers if title.startswith('ray::') else (
                    self.services if any(name in ' '.join(c.decode(errors='replace') for c in command[:2])
                                         for name in ('gcs_server', 'raylet', 'dashboard', 'log_monitor',
                                                      'monitor.py', 'runtime_env')) else None)
                if kind is None:
                    continue
                rss = rss_kib(entry.name)
                if rss:
                    kind[entry.name] = max(kind.get(entry.name, 0), rss)
                    if kind is self.workers and title != 'ray::IDLE':
                        self.busy.add(entry.name)
            self._stop.wait(0.1)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def no_op(item):
    return dict(item['row'])


def measure(fleet, cpus, tasks_noop):
    from phev_fleet.cli.fleet_plan import plan_commuter, plan_items
    from phev_fleet.ray_support import run_tasks, start_ray

    shutil.rmtree(fleet / 'plans', ignore_errors=True)
    items = plan_items(fleet, [('detailed', 'detailed', ''), ('dp', 'dp', '')])
    started = time.perf_counter()
    ray = start_ray(argparse.Namespace(address=None, cpus=cpus))
    init_s = time.perf_counter() - started
    try:
        with RaySampler() as sampler:
            started = time.perf_counter()
            rows = run_tasks(ray, plan_commuter, items, 'bench', log=lambda text: None)
            plan_wall = time.perf_counter() - started
        assert all(row['status'] == 'ok' for row in rows), [row for row in rows if row['status'] != 'ok']
        started = time.perf_counter()
        run_tasks(ray, no_op, [{'row': {'i': i}} for i in range(tasks_noop)], 'noop', log=lambda text: None)
        noop_wall = time.perf_counter() - started
    finally:
        ray.shutdown()
    return {
        'cpus': cpus, 'tasks': len(rows), 'init_s': init_s, 'plan_wall_s': plan_wall,
        'task_s': [row['task_seconds'] for row in rows], 'noop_per_task_s': noop_wall / tasks_noop,
        'worker_rss_mib': [kib / 1024 for pid, kib in sampler.workers.items() if pid in sampler.busy],
        'idle_rss_mib': [kib / 1024 for pid, kib in sampler.workers.items() if pid not in sampler.busy],
        'service_rss_mib': sum(sampler.services.values()) / 1024,
    }


def collect(quick):
    os.environ.setdefault('RAY_AUTH_MODE', 'disabled')
    from phev_fleet.cli import fleet_synth

    commuters = 6 if quick else COMMUTERS
    folder = Path(tempfile.mkdtemp(prefix='bench_fleet_'))
    fleet = folder / 'fleet'
    try:
        assert fleet_synth.main(['--commuters', str(commuters), '--seed', '2026', '--out', str(fleet),
                                 '--compare-commuters', '0']) == 0
        one, two = measure(fleet, 1, 200), measure(fleet, 2, 200)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rate1, rate2 = one['tasks'] / one['plan_wall_s'], two['tasks'] / two['plan_wall_s']
    efficiency = rate2 / (2 * rate1)
    task_cost = statistics.mean(one['task_s'])            # per plan task, both methods mixed
    overhead = one['noop_per_task_s']
    per_commuter = 2 * (task_cost + overhead)              # two plans (detailed, dp) per commuter
    workers = two['worker_rss_mib']
    rows = [
        (f'plan tasks, 1 worker ({commuters} commuters x 2 methods)', f"{rate1:.2f} tasks/s "
         f"({one['plan_wall_s']:.1f} s)", '-', f"Ray start {one['init_s']:.1f} s"),
        ('plan tasks, 2 workers', f"{rate2:.2f} tasks/s ({two['plan_wall_s']:.1f} s)", '-',
         f"Ray start {two['init_s']:.1f} s"),
        ('parallel efficiency, 2 workers', f'{efficiency:.0%}', '-', 'rate(2) / (2 rate(1))'),
        ('plan task cost (mean, 1 worker)', f"{task_cost:.2f} s (max {max(one['task_s']):.1f} s)", '-',
         f"2 workers: {statistics.mean(two['task_s']):.2f} s (the same tasks, sharing the machine)"),
        ('Ray per-task overhead (no-op task, 1 worker)', f'{overhead * 1e3:.2f} ms', '-',
         f"{overhead / task_cost:.2%} of a plan task; 2 workers {two['noop_per_task_s'] * 1e3:.2f} ms"),
        ('memory per Ray worker (peak RSS, 2 workers)',
         f"{max(workers):.0f} MiB max, {statistics.mean(workers):.0f} MiB mean of {len(workers)} that ran tasks",
         '-', f"idle workers {', '.join(f'{m:.0f}' for m in two['idle_rss_mib']) or 'none'} MiB; Ray services "
              f"{two['service_rss_mib']:.0f} MiB"),
    ]
    for cores in (2, 64, 1024):
        wall = PROJECTED * per_commuter / (cores * (efficiency if cores > 1 else 1.0))
        rows.append((f'projection: {PROJECTED} commuters x 2 plans on {cores} cores',
                     f'{wall / 3600:.1f} h', '-',
                     f'{PROJECTED} x 2 x ({task_cost:.2f} + {overhead * 1e3:.1f}e-3) s / ({cores} x {efficiency:.2f})'))
    return rows


if __name__ == '__main__':
    sys.exit(bench_main(__doc__, collect))
