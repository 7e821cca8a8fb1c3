"""One commuter's evaluation (fleet_eval's Ray task): every validation trip driven by every
strategy with the commute's library engine (phev_comparison.library_engine.drive, the
compiled loop of the nodes' code, no ROS), plus the two yardsticks (the
constant-lambda oracle, phev_ecms.oracle, and the hindsight bound), and the
charge-balanced comparison against CDCS as the commute report does it: fuel corrected to
x_f with the detailed plan's marginal cost of charge, only trips every strategy completed
within phev_core.charge_balance.SOC_TARGET_TOLERANCE of x_f (like-for-like), misses flagged.
Unlike the commute report, a strategy that misses x_f on every trip of a commuter takes
those trips out here too (the report keeps it in the table, flagged).
"""

import math
import time
from pathlib import Path

from phev_comparison.strategies import RUN_STRATEGIES

# The strategies fleet_eval drives: rows of the commute's table (phev_comparison.strategies),
# where the commuter has the plan (fleet_plan --methods: the method's, or for an ECMS
# variant its plan key, detailed_preview) and, for a calibrated law, its calibration;
# CDCS takes x_f from the detailed plan.
STRATEGIES = tuple(RUN_STRATEGIES[name] for name in (
    'cdcs', 'soc_ref_detailed', 'cost_to_go_pi', 'soc_ref_detailed_cal', 'soc_ref_simplified_cal', 'cost_to_go_cal',
    'cost_to_go_expected_cal', 'soc_ref_detailed_preview'))
ORACLE = 'constant_lambda_oracle'


def evaluate_commuter(fleet, commuter, plan_paths, trips=None, bound=True):
    """(run rows, summary rows) of one commuter. ``plan_paths``: plan key -> plan bag (relative to ``fleet``)."""
    from phev_core.plan import load_plan
    from phev_core.charge_balance import kg_per_unit_soc
    from phev_core.scenario import load_scenario
    from phev_core.trip_bag import read_trip_bag
    from phev_comparison.library_engine import drive as drive_trip
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_ecms.equivalence import LAWS, LawSettings
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig
    from phev_fleet.ray_support import vehicle_model
    from phev_comparison.yardsticks import plant_bound

    start = time.perf_counter()
    model = vehicle_model()
    scenario = load_scenario(Path(fleet) / commuter['scenario'])
    plans = {method: load_plan(Path(fleet) / path) for method, path in plan_paths.items()}
    if 'detailed' not in plans:
        raise ValueError(f"{commuter['commuter_id']}: no detailed plan (the charge balance needs its lambda0)")
    kg_per_soc = kg_per_unit_soc(plans['detailed'].lambda0)
    settings = LawSettings(final_soc=scenario.final_soc)
    runs = []
    config = PlantConfig(initial_soc=scenario.initial_soc)
    controllers = {controller: ecms_variant_settings(controller) for controller in {s.controller for s in STRATEGIES}}

    def drive(trip, law, controller=''):
        """``trip`` in the commute's library engine, with the ECMS variant ``controller``."""
        period, preview = controllers[controller]
        return drive_trip(model, trip, law, config, period, record=False, preview=preview).result

    for bag in scenario.validation[:trips]:
        trip = read_trip_bag(bag)
        for strategy in STRATEGIES:
            key = strategy.plan_key
            if key not in plans:
                continue
            if LAWS[strategy.law].needs_calibration and plans[key].calibration is None:
                continue
            law = LAWS[strategy.law].from_plan(plans[key], settings)
            began = time.perf_counter()
            result = drive(trip, law, strategy.controller)
            runs.append(_run_row(commuter, trip.name, strategy.name, result.fuel_kg, result.final_soc,
                                 result.ah_throughput, scenario.final_soc, kg_per_soc, time.perf_counter() - began))
        oracle = constant_lambda_oracle(lambda law: drive(trip, law), scenario.final_soc, trip.name)
        runs.append(_run_row(commuter, trip.name, ORACLE, oracle.fuel_kg, oracle.final_soc, oracle.ah_throughput,
                             scenario.final_soc, kg_per_soc, oracle.seconds, lambda_star=oracle.lambda_star))
        if bound:
            began = time.perf_counter()
            limit = plant_bound(model, trip, scenario.initial_soc, scenario.final_soc)
            runs.append(_run_row(commuter, trip.name, 'hindsight_bound', limit.fuel_kg, limit.final_soc,
                                 limit.ah_throughput, scenario.final_soc, kg_per_soc, time.perf_counter() - began))
    return runs, summarise(commuter, runs, time.perf_counter() - start)


def _run_row(commuter, trip, strategy, fuel, final_soc, ah, target, kg_per_soc, seconds, lambda_star=math.nan):
    from phev_core.charge_balance import fuel_at_target, misses_target

    return dict(commuter_id=commuter['commuter_id'], trip=trip, strategy=strategy, fuel_kg=fuel, final_soc=final_soc,
                ah_throughput=ah, fuel_at_xf_kg=fuel_at_target(fuel, final_soc, target, kg_per_soc),
                misses_target=misses_target(final_soc, target), seconds=seconds, lambda_star=lambda_star)


def summarise(commuter, runs, seconds):
    """Per strategy: mean fuel at x_f over the trips every strategy completed, its saving
    against CDCS and its shares of the oracle's and the bound's savings."""
    trips = sorted({r['trip'] for r in runs})
    by = {(r['trip'], r['strategy']): r for r in runs}
    strategies = sorted({r['strategy'] for r in runs})
    usable = [t for t in trips if all((t, s) in by and not by[t, s]['misses_target'] for s in strategies)]
    mean = lambda s: sum(by[t, s]['fuel_at_xf_kg'] for t in usable) / len(usable) if usable else math.nan
    cdcs, bound = mean('cdcs'), mean('hindsight_bound') if 'hindsight_bound' in strategies else math.nan
    oracle = mean(ORACLE) if ORACLE in strategies else math.nan
    rows = []
    for strategy in strategies:
        value = mean(strategy)
        saving = (cdcs - value) / cdcs * 100.0 if usable and cdcs > 0 else math.nan
        share = (cdcs - value) / (cdcs - bound) * 100.0 if usable and cdcs - bound > 1e-9 else math.nan
        oracle_share = (cdcs - value) / (cdcs - oracle) * 100.0 if usable and cdcs - oracle > 1e-9 else math.nan
        rows.append(dict(commuter_id=commuter['commuter_id'], distance_km=commuter['distance_km'],
                         route_type=commuter['route_type'], hilliness=commuter['hilliness'], band=commuter['band'],
                         strategy=strategy, trips_used=len(usable), trips=len(trips), fuel_at_xf_kg=value,
                         saving_vs_cdcs_pct=saving, saving_g_per_trip=(cdcs - value) * 1000.0 if usable else math.nan,
                         share_of_bound_pct=share, share_of_oracle_pct=oracle_share,
                         misses=sum(by[t, strategy]['misses_target'] for t in trips if (t, strategy) in by),
                         eval_seconds=seconds))
    return rows


def plan_paths_of(index_rows, commuter_id):
    return {row['method']: row['path'] for row in index_rows
            if row['commuter_id'] == commuter_id and row['status'] == 'ok'}
