"""A fleet's plan store on disk: where each commuter's trips and plans live, and the one
way a stored plan is read, or computed and stored on a miss (fleet_plan's Ray tasks and
planner_node's plan server both go through ``stored_or_computed_plan``).

    FLEET/commuters/<shard>/<id>/scenario.yaml + trip bags     (phev_fleet fleet_synth)
    FLEET/plans/<shard>/<id>/<method>/                         plan bags (phev_core.plan)

Commuters are sharded ``SHARD_SIZE`` to a folder (``c000123`` in ``s0000``), so no folder
holds 100 000 entries. The Parquet manifest and index beside them are phev_fleet.store's.
"""

import os
import shutil
from pathlib import Path

from phev_core.errors import InputError

SHARD_SIZE = 1000


def shard(commuter_id):
    """Shard folder name of a commuter id 'c000123' (index // SHARD_SIZE)."""
    if len(commuter_id) < 2 or commuter_id[0] != 'c' or not commuter_id[1:].isdigit():
        raise InputError('fleet', 'route_id', commuter_id, "expected a commuter id like 'c000123'")
    return f's{int(commuter_id[1:]) // SHARD_SIZE:04d}'


def commuter_dir(fleet, commuter_id):
    return Path(fleet) / 'commuters' / shard(commuter_id) / commuter_id


def plan_dir(fleet, commuter_id, method):
    return Path(fleet) / 'plans' / shard(commuter_id) / commuter_id / method


def stored_or_computed_plan(fleet, commuter_id, method, model, soc_points=400, log=None, refine=None, key=None):
    """(plan, computed): the commuter's stored ``method`` plan, or, if it is missing or not a
    valid plan bag, the plan computed from the commuter's training trips and scenario window
    and stored; ``refine(plan, scenario)`` -> plan, if given, comes between (fleet_plan's
    closed-loop calibration, which needs the plant and the ECMS this layer does not import). The bag is written in a
    sibling folder and renamed, so a process killed while
    writing leaves no half bag where a reader looks. ``key``: the plan's folder name, if not
    the method's (a plan calibrated for an ECMS variant, phev_comparison.strategies.plan_key)."""
    from phev_core.plan import load_plan
    from phev_planner.methods import compute_plan
    from phev_planner.scenario_route import fit_scenario_route

    path = plan_dir(fleet, commuter_id, key or method)
    scenario_path = commuter_dir(fleet, commuter_id) / 'scenario.yaml'
    if path.exists():
        try:
            return load_plan(path), False
        except InputError:
            shutil.rmtree(path)                    # not a valid plan: planned again
    if not scenario_path.exists():
        raise InputError(scenario_path, 'route_id', commuter_id, f"no such commuter in the fleet {fleet}")
    scenario, fit = fit_scenario_route(scenario_path, per_trip=method == 'dp_expected')
    plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method, soc_points=soc_points,
                        log=log)
    if refine is not None:
        plan = refine(plan, scenario)
    # in a sibling folder, so the bag keeps its name: <method>/<method>_0.mcap
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(f'.partial-{path.name}-*'):
        shutil.rmtree(stale, ignore_errors=True)
    partial = path.parent / f'.partial-{path.name}-{os.getpid()}'
    plan.save(partial / path.name)
    os.replace(partial / path.name, path)
    partial.rmdir()
    return plan, True
