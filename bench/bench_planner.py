"""Planner benchmarks on a ~50 km route with N ~ 500 segments (the budgets of docs/architecture.md, "Performance
budgets").

The route: the expressway commute there and back (A -> B -> A, 48-49 km), each way
fitted from its training trips and joined. Figures: one convex solve per model (median
of 5 re-solves; at N ~ 500 each solve is canonicalised with its values in place, see
phev_planner.convex.DPP_MAX_SEGMENTS), the whole threshold iteration
per model, the DP with M = 400 SoC points and all gears and engine states, the whole
plan (all three methods). Baseline in the same run: a plain-Python loop DP (state by
state, control by control) on a reduced grid, against the vectorised DP on that grid.

Usage: python bench/bench_planner.py   (workspace sourced)
"""

import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from phev_planner.dp import UNREACHABLE

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402


def round_trip_route(segment_m, grid_m):
    from phev_core.route_model import RouteModel
    from phev_planner.scenario_route import fit_scenario_route

    _, out = fit_scenario_route(ROOT / 'bags' / 'expressway_ab' / 'scenario.yaml', segment_m, grid_m)
    _, back = fit_scenario_route(ROOT / 'bags' / 'expressway_ba' / 'scenario.yaml', segment_m, grid_m)
    a, b = out.model, back.model
    boundaries = np.concatenate((a.boundaries_m, a.boundaries_m[-1] + b.boundaries_m[1:]))
    speed = np.concatenate((a.boundary_speed, b.boundary_speed[1:]))
    speed[len(a.boundary_speed) - 1] = 0.0          # a stop at B, where the two trips meet
    altitude = np.concatenate((a.boundary_altitude, b.boundary_altitude[1:] - b.boundary_altitude[0]
                               + a.boundary_altitude[-1]))
    return RouteModel('expressway_round_trip', boundaries, speed, altitude)


def naive_dp(problem):
    """The recursion of Eq. 17 written as plain loops (baseline only; same conventions:
    UNREACHABLE for states that cannot reach x_f, the penalty interpolated on the grid)."""
    grid = problem.grid.tolist()
    values = [problem.recharge_cost(x) if x >= problem.final_soc else UNREACHABLE for x in grid]
    penalty = problem.grid_penalty.tolist()
    c = problem.controls
    v, model = problem.vehicle, problem.model
    step = grid[1] - grid[0]
    for k in range(problem.inputs.count - 1, -1, -1):
        new = []
        future_values = [value + pen for value, pen in zip(values, penalty)]
        for x in grid:
            best = math.inf
            ocv = model.a0 * x + model.a1
            for j in range(problem.controls_per_stage):
                if not c['feasible'][k, j]:
                    continue
                disc = ocv * ocv - 4 * v.cell_resistance * c['battery_power'][k, j] / v.cells_in_series
                if disc < 0:
                    continue
                current = (ocv - math.sqrt(disc)) / (2 * v.cell_resistance)
                if not v.cell_current_min <= current <= v.cell_current_max:
                    continue
                x_next = x - problem.inputs.time[k] * current / v.cell_capacity_c
                position = (x_next - grid[0]) / step
                if not 0 <= position <= len(grid) - 1:
                    best = min(best, c['fuel_cost'][k, j] + UNREACHABLE)
                    continue
                i = min(int(position), len(grid) - 2)
                w = position - i
                future = future_values[i] + w * (future_values[i + 1] - future_values[i])
                best = min(best, c['fuel_cost'][k, j] + future)
            new.append(best)
        values = new
    return values


def hindsight_row(model):
    """The hindsight-bound DP on one 48 km trip at 1 s stages (the comparison's bound, on the
    plant's physics with its shortcuts), on every core; baselines: the same on one thread,
    and the bound as it was before (the planning model's physics, every state and control)."""
    import numba

    from phev_core.trip_bag import read_trip_bag
    from phev_planner.hindsight import hindsight_bound

    trip = read_trip_bag(ROOT / 'bags' / 'gothenburg_commute' / 'synthetic_00')
    cores = numba.config.NUMBA_NUM_THREADS
    times = {}
    for label, threads, options in (('bound', cores, {}), ('one thread', 1, {}),
                                    ('before', cores, dict(physics='model', shortcuts=False))):
        numba.set_num_threads(threads)
        start = time.perf_counter()
        bound = hindsight_bound(model, trip, 0.85, 0.30, **options)
        times[label] = time.perf_counter() - start
    numba.set_num_threads(cores)
    return (f'hindsight-bound DP (plant physics), {trip.length_m / 1000:.0f} km trip, {bound.stages} stages of 1 s',
            f"{times['bound']:.1f} s on {cores} threads", '< 10 s (moonshot < 3 s)',
            f"one thread: {times['one thread']:.1f} s; before (model physics, no shortcuts): {times['before']:.1f} s")


CANONICALISATION_CHILD = """
import resource, sys, time
sys.path.insert(0, {bench!r})
import bench_planner
import phev_planner.convex as convex
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle
if {dpp}:
    convex.DPP_MAX_SEGMENTS = 10 ** 9          # the parametrised canonicalisation at any size
model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
route = bench_planner.round_trip_route(segment_m=98.0, grid_m=9.8)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
solution = convex.ConvexPlanner(model, route, 0.85, 0.30, 'detailed').optimise_threshold()
print(time.perf_counter() - start, before / 1024, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
      solution.cost_eur)
"""


def canonicalisation_row():
    """The detailed threshold iteration in a fresh process each way: canonicalised per solve
    (the planner at N ~ 500) against one parametrised (DPP) canonicalisation; time, the
    process's peak RSS before and after, and the optimal cost (must agree)."""
    import subprocess

    figures = {}
    for dpp in (False, True):
        code = CANONICALISATION_CHILD.format(bench=str(Path(__file__).resolve().parent), dpp=dpp)
        out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout
        figures[dpp] = [float(v) for v in out.split()[-4:]]
    (t, before, peak, cost), (t_dpp, _, peak_dpp, cost_dpp) = figures[False], figures[True]
    return ('detailed convex, threshold iteration, fresh process', f'{t:.2f} s, peak RSS {peak:.0f} MiB '
            f'(before it {before:.0f})', '-', f'one DPP canonicalisation: {t_dpp:.2f} s, {peak_dpp:.0f} MiB; '
            f'costs agree within {abs(cost - cost_dpp) / cost:.0e}')


def collect(quick=False):
    """The rows (figure, value, budget, baseline) of this benchmark."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_planner.convex import ConvexPlanner
    from phev_planner.dp import DPProblem
    from phev_planner.methods import compute_plan

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    route = round_trip_route(segment_m=98.0, grid_m=9.8)
    x0, xf = 0.85, 0.30
    rows = [('route', f'{route.boundaries_m[-1] / 1000:.1f} km, N = {route.segments}', 'N = 500', '-')]
    for method, budget in (('simplified', '< 0.3 s'), ('detailed', '< 0.5 s')):
        planner = ConvexPlanner(model, route, x0, xf, method)
        planner.solve(0.0)                      # first solve (canonicalises, on a short route)
        times = [planner.solve(150.0)[2] for _ in range(5)]
        rows.append((f'{method} convex, one solve', f'{statistics.median(times):.3f} s (max {max(times):.3f})', budget,
                     '-'))
        start = time.perf_counter()
        solution = planner.optimise_threshold()
        rows.append((f'{method} convex, threshold iteration', f'{time.perf_counter() - start:.2f} s, '
                     f'{len(solution.solves)} solves, {solution.status}', '(whole plan < 10 s)', '-'))
    DPProblem(model, route, x0, xf, soc_points=40).solve()          # loads the compiled recursion
    problem = DPProblem(model, route, x0, xf, soc_points=400)
    start = time.perf_counter()
    solution = problem.solve()
    rows.append(('DP, M = 400, all gears and engine states', f'{time.perf_counter() - start:.2f} s '
                 f'({solution.controls_per_stage} controls per stage)', '< 1 s', '-'))
    small = DPProblem(model, route, x0, xf, soc_points=40)
    start = time.perf_counter()
    naive = naive_dp(small)
    naive_time = time.perf_counter() - start
    start = time.perf_counter()
    fast = small.solve()
    fast_time = time.perf_counter() - start
    naive = np.array(naive)
    finite = naive < 100.0       # trip prices; near-unreachable values (~1e5..1e6) lose digits in float32
    agree = float(np.max(np.abs(naive[finite] - fast.cost_to_go[0][finite]))) if finite.any() else math.nan
    rows.append(('DP baseline: plain loops, M = 40', f'{naive_time:.2f} s', '-',
                 f'compiled, M = 40: {fast_time:.3f} s ({naive_time / fast_time:.0f}x), '
                 f'J_0 agrees within {agree:.1e} EUR'))
    rows.append(canonicalisation_row())
    rows.append(hindsight_row(model))
    start = time.perf_counter()
    for method in ('detailed', 'simplified', 'dp'):     # dp_expected needs trips' speeds: not a route's plan
        compute_plan(model, route, x0, xf, method)
    rows.append(('whole plan (detailed + simplified + dp)', f'{time.perf_counter() - start:.2f} s', '< 10 s', '-'))
    return rows



def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
