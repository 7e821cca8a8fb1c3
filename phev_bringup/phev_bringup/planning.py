"""The plans of a scenario (paper Secs. 3-4): the route model fitted to the training trips,
a plan of every planner method, each calibrated in closed loop on the training trips
(phev_bringup.calibration).
"""

import time
from pathlib import Path


def plan_scenario(scenario_path, out_dir, log=print, vehicle='', calibrate=True, jobs=2, methods=None):
    """A plan of every planner method (or of ``methods``) for a scenario into
    out_dir/plans/<method>, calibrated in closed loop on the scenario's training trips
    (phev_bringup.calibration; its grid and scores in plans/<method>_calibration.csv):
    every plan, or the plan keys in ``calibrate`` when it is a set (RunStrategy.plan_key: a
    method's plan calibrated for an ECMS variant goes to plans/<method>_<variant>), none
    when False; returns the scenario and the paths by plan key."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_planner.methods import PLANNER_METHODS, compute_plan
    from phev_planner.scenario_route import fit_scenario_route
    from phev_bringup.calibration import (CalibrationSettings, calibrate_plan, calibration_line, hindsight_line,
                                          hindsight_reference, uses_hindsight, write_calibration_scores)
    from phev_bringup.run_spec import ecms_variant_settings
    from phev_bringup.strategies import CONTROLLERS, plan_key

    model = fit_quasi_static_model(load_vehicle(vehicle or default_vehicle_path()))
    methods = [m for m in PLANNER_METHODS if methods is None or m in methods]
    scenario, fit = fit_scenario_route(scenario_path, per_trip='dp_expected' in methods)
    log(f"route {scenario.route_id}: {fit.model.segments} segments from {len(fit.trip_names)} training trips "
        f"(speed fit RMS {fit.speed_rms:.2f} m/s)")
    calibrated = set(methods) if calibrate is True else set(calibrate or ())
    settings = CalibrationSettings.from_config() if calibrated else None
    training = [read_trip_bag(bag) for bag in scenario.training] if calibrated else []
    hindsight = None
    keys = {plan_key(method, controller): (method, controller) for method in methods for controller in CONTROLLERS}
    if any(uses_hindsight(keys[key][0], settings.reference_blend) for key in calibrated & set(keys)):
        started = time.monotonic()
        hindsight = hindsight_reference(model, fit.model, training, scenario.initial_soc, scenario.final_soc, jobs)
        log(f"  {hindsight_line(hindsight, settings.reference_blend)} ({time.monotonic() - started:.1f} s)")
    paths = {}
    for method in methods:
        plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method)
        log(f"plan {method}: predicted cost {plan.predicted_cost_eur:.3f} EUR, {plan.solve_time_s:.2f} s, "
            f"{plan.size_bytes} bytes")
        for controller in CONTROLLERS:
            key = plan_key(method, controller)
            if controller and key not in calibrated:
                continue                # a variant's plan exists only calibrated for it
            result = plan
            if key in calibrated:
                period, preview = ecms_variant_settings(controller)
                started = time.monotonic()
                result, trials = calibrate_plan(model, plan, training, scenario.initial_soc, settings, jobs=jobs,
                                                decision_period_s=period, hindsight=hindsight, preview=preview)
                log(f"  {calibration_line(result)}{f' (ECMS {controller})' if controller else ''} "
                    f"({len(trials) * len(training)} closed-loop runs, {time.monotonic() - started:.1f} s)")
                write_calibration_scores(Path(out_dir) / 'plans' / f"{key}_calibration.csv", trials)
            result.stamp_ns = time.time_ns()
            paths[key] = result.save(Path(out_dir) / 'plans' / key)
    return scenario, paths
