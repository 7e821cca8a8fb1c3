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

The package goes one way: ``reading`` (bags and yardstick files into RunFigures), then
``summary`` (charge balance, like-for-like trips, the table, the ledger totals), then
``targets`` (the claims with their margins), then ``writing`` and ``figures``; ``manifest``
is what commute set out to run. ``report()`` is the whole of it for one commute folder.
"""

import os
from pathlib import Path

from phev_comparison.report.manifest import MANIFEST, read_manifest, write_manifest
from phev_comparison.report.reading import (
    BOUND,
    BOUND_REPLAY,
    ORACLE,
    STRATEGY_LABELS,
    STRATEGY_ORDER,
    TABLE_ORDER,
    YARDSTICKS,
    RunFigures,
    read_bound_replays,
    read_bounds,
    read_oracles,
    read_run,
)
from phev_comparison.report.summary import change, charge_balance, headline_trips, share, summarise
from phev_comparison.report.targets import PRECOMPUTED, share_verdict
from phev_comparison.report.writing import format_table, write_report
from phev_core.errors import InputError

__all__ = ['BOUND', 'BOUND_REPLAY', 'MANIFEST', 'ORACLE', 'PRECOMPUTED', 'STRATEGY_LABELS', 'STRATEGY_ORDER',
           'TABLE_ORDER', 'YARDSTICKS', 'RunFigures', 'change', 'charge_balance', 'format_table', 'headline_trips',
           'read_manifest', 'read_run', 'report', 'share', 'share_verdict', 'summarise', 'write_manifest',
           'write_report']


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
