"""The plans of a scenario (paper Secs. 3-4): the route model fitted to the training trips,
a plan of every planner method, each calibrated in closed loop on the training trips
(phev_comparison.calibration). A plan is reused from the cache (phev_core.cache) where its
training trips, scenario numbers, vehicle, settings and code are all the same.
"""

import time
from pathlib import Path

from phev_core.cache import Cache, bag_fingerprint, fingerprint

PLAN_KIND = 'plan'


def plan_scenario(scenario_path, out_dir, log=print, vehicle='', calibrate=True, jobs=2, methods=None, cache=None):
    """A plan of every planner method (or of ``methods``) for a scenario into
    out_dir/plans/<method>, calibrated in closed loop on the scenario's training trips
    (phev_comparison.calibration; its grid and scores in plans/<method>_calibration.csv):
    every plan, or the plan keys in ``calibrate`` when it is a set (RunStrategy.plan_key: a
    method's plan calibrated for an ECMS variant goes to plans/<method>_<variant>), none
    when False; each taken from ``cache`` (a phev_core.cache.Cache) where it holds it;
    returns the scenario and the paths by plan key."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_planner.methods import PLANNER_METHODS, compute_plan
    from phev_planner.scenario_route import fit_scenario_route
    from phev_comparison.calibration import (CalibrationSettings, calibrate_plan, calibration_line,
                                             oracle_trajectory_line, oracle_trajectory, uses_oracle_trajectory,
                                             write_calibration_scores)
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_comparison.strategies import CONTROLLERS, plan_key

    cache = cache or Cache(None)
    plans_dir = Path(out_dir) / 'plans'
    vehicle_data = load_vehicle(vehicle or default_vehicle_path())
    model = fit_quasi_static_model(vehicle_data)
    methods = [m for m in PLANNER_METHODS if methods is None or m in methods]
    per_trip = 'dp_expected' in methods
    scenario, fit = fit_scenario_route(scenario_path, per_trip=per_trip)
    log(f"route {scenario.route_id}: {fit.model.segments} segments from {len(fit.trip_names)} training trips "
        f"(speed fit RMS {fit.speed_rms:.2f} m/s)")
    calibrated = set(methods) if calibrate is True else set(calibrate or ())
    settings = CalibrationSettings.from_config() if calibrated else None
    common = {'route_id': scenario.route_id, 'initial_soc': scenario.initial_soc, 'final_soc': scenario.final_soc,
              'training': [bag_fingerprint(bag) for bag in scenario.training], 'per_trip_fit': per_trip,
              'vehicle': fingerprint(vehicle_data)} if cache.enabled else {}
    # computed only when a plan is not in the cache
    training, oracle_runs, plans = None, None, {}
    plan_lines, shown = {}, set()     # the plan line of each method, and the methods whose line was logged
    paths = {}
    for method in methods:
        for controller in CONTROLLERS:
            key = plan_key(method, controller)
            if controller and key not in calibrated:
                continue                # a variant's plan exists only calibrated for it
            variant = ecms_variant_settings(controller) if key in calibrated else None
            entry_key = cache.key(PLAN_KIND, {**common, 'method': method, 'controller': controller,
                                              'calibration': settings.for_controller(controller)
                                              if key in calibrated else None,
                                              'variant': variant})
            files = {key: plans_dir / key}
            if key in calibrated:
                files[f"{key}_calibration.csv"] = plans_dir / f"{key}_calibration.csv"
            hit = cache.lookup(PLAN_KIND, entry_key)
            if hit:
                folder, entry = hit
                cache.restore(folder, {name: path.relative_to(plans_dir) for name, path in files.items()}, plans_dir)
                for index, line in enumerate(entry['log']):
                    if index or method not in shown:     # a method's plan line once
                        log(f"{line} [cached]")
                shown.add(method)
                paths[key] = plans_dir / key
                continue
            if method not in plans:
                plans[method] = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method)
                plan_lines[method] = (f"plan {method}: predicted cost {plans[method].predicted_cost_eur:.3f} EUR, "
                                      f"{plans[method].solve_time_s:.2f} s, {plans[method].size_bytes} bytes")
                if method not in shown:
                    log(plan_lines[method])
                    shown.add(method)
            lines = [plan_lines[method]]
            result = plans[method]
            if key in calibrated:
                own = settings.for_controller(controller)
                if training is None:
                    training = [read_trip_bag(bag) for bag in scenario.training]
                if oracle_runs is None and uses_oracle_trajectory(method, own.reference_blend):
                    started = time.monotonic()
                    oracle_runs = oracle_trajectory(model, fit.model, training, scenario.initial_soc,
                                                    scenario.final_soc, jobs)
                    log(f"  {oracle_trajectory_line(oracle_runs, own.reference_blend)} "
                        f"({time.monotonic() - started:.1f} s)")
                period, preview = variant
                started = time.monotonic()
                result, trials = calibrate_plan(model, result, training, scenario.initial_soc, own, jobs=jobs,
                                                decision_period_s=period, oracle_runs=oracle_runs, preview=preview)
                lines.append(f"  {calibration_line(result)}{f' (ECMS {controller})' if controller else ''} "
                             f"({len(trials) * len(training)} closed-loop runs, {time.monotonic() - started:.1f} s)")
                log(lines[-1])
                write_calibration_scores(plans_dir / f"{key}_calibration.csv", trials)
            result.stamp_ns = time.time_ns()
            paths[key] = result.save(plans_dir / key)
            cache.store(PLAN_KIND, entry_key, files, description={'plan': key, 'route_id': scenario.route_id},
                        log_lines=lines)
    return scenario, paths
