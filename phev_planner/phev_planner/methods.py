"""The planner methods and how each computes a plan (the Plan contract is phev_core.plan).

``PLANNER_METHODS`` is the registry: method name -> a class whose ``compute`` turns a
route model and a SoC window into a Plan. 'detailed' and 'simplified' are Approach A
(the convex programs of Sec. 3.1 with the threshold iteration), 'dp' is Approach B
(Sec. 3.2) and 'dp_expected' the same DP with J the expected cost over the training
trips' own demands (the robustness of Sec. 6; phev_planner.dp ``scenario_inputs``), the
trajectory on the mean route: it needs a route model fitted from trips. Adding a method is one class here, one line in
the registry, its
PlanMethod line in phev_core.plan and its METHOD_* constant in DischargePlan.msg
(tests/test_registries.py holds the three together).
"""

import time

import numpy as np

from phev_core.errors import InputError
from phev_core.plan import PLAN_METHODS, Plan


class ConvexMethod:
    """Approach A: SoC reference and lambda0 from a convex program (Table 2)."""

    def __init__(self, name):
        self.name = name

    def compute(self, model, route, initial_soc, final_soc, log, soc_points):
        from phev_planner.convex import ConvexPlanner

        solve_log = []
        planner = ConvexPlanner(model, route, initial_soc, final_soc, self.name)
        _log_clipped(planner.inputs, log)
        solution = planner.optimise_threshold(log=lambda text: (log(text), solve_log.append(text)))
        plan = Plan(route.route_id, self.name, route, initial_soc, final_soc, soc_reference=solution.soc,
                    lambda0=solution.lambda0, predicted_fuel_kg=solution.fuel_kg,
                    predicted_cost_eur=solution.cost_eur, solver='cvxpy/Clarabel', status=solution.status,
                    solve_time_s=solution.solve_time_s)
        plan.log = solve_log
        if solution.status != 'optimal':
            log(f"{self.name}: solver status {solution.status} (reported in the plan)")
        return plan


class DynamicProgrammingMethod:
    """Approach B: the cost-to-go J(z, x) on a SoC grid (Eq. 17); ``expected``: J the mean
    over the demands of the trips the route was fitted to (RouteModel.trip_speeds)."""

    def __init__(self, name, expected=False):
        self.name, self.expected = name, expected

    def compute(self, model, route, initial_soc, final_soc, log, soc_points):
        from phev_planner.dp import DPProblem
        from phev_planner.segments import segment_inputs

        scenarios = None
        if self.expected:
            if route.trip_speeds is None:
                raise InputError('plan request', 'method', self.name, "needs the training trips' speeds: a route "
                                 "model fitted from trips (the plan's own route carries none)")
            # a trip's own peaks beyond the powertrain are clipped to it, as the car falls behind there
            scenarios = [segment_inputs(trip, model, tolerance=np.inf) for trip in route.trip_routes()]
        log(f"{self.name}: {route.segments} segments x {soc_points} SoC points"
            + (f", the demands of {len(scenarios)} trips" if scenarios else ''))
        problem = DPProblem(model, route, initial_soc, final_soc, soc_points=soc_points, scenario_inputs=scenarios)
        _log_clipped(problem.inputs, log)
        try:
            solution = problem.solve()
        except ValueError as error:
            raise InputError('plan request', 'initial_soc', initial_soc, f"{self.name}: {error}") from None
        return Plan(route.route_id, self.name, route, initial_soc, final_soc, soc_reference=solution.soc,
                    lambda0=float(np.interp(initial_soc, solution.soc_grid, np.gradient(
                        solution.cost_to_go[0].astype(float), solution.soc_grid.astype(float)))),
                    soc_grid=solution.soc_grid, cost_to_go=solution.cost_to_go,
                    predicted_fuel_kg=solution.fuel_kg, predicted_cost_eur=solution.cost_eur,
                    solver=f'numpy dp, {solution.controls_per_stage} controls per stage', status='optimal',
                    solve_time_s=solution.solve_time_s)


PLANNER_METHODS = {method.name: method for method in (
    ConvexMethod('detailed'),
    ConvexMethod('simplified'),
    DynamicProgrammingMethod('dp'),
    DynamicProgrammingMethod('dp_expected', expected=True),
)}
assert set(PLANNER_METHODS) == set(PLAN_METHODS), 'every plan method needs a planner method'


def parse_methods(text, option='--methods'):
    """The method names of a comma-separated option value; InputError naming the unknown ones."""
    methods = [m.strip() for m in text.split(',') if m.strip()]
    unknown = [m for m in methods if m not in PLANNER_METHODS]
    if unknown or not methods:
        raise InputError(option, 'methods', text, f"unknown {unknown}; expected some of {sorted(PLANNER_METHODS)}")
    return methods


def compute_plan(model, route, initial_soc, final_soc, method, soc_points=400, log=None, start_position_m=0.0):
    """Plan ``method`` on ``route`` (from ``start_position_m``, for re-planning) and SoC window."""
    if method not in PLANNER_METHODS:
        raise InputError('plan request', 'method', method, f"expected one of {sorted(PLANNER_METHODS)}")
    remaining = route.remaining(start_position_m) if start_position_m > 0 else route
    log = log or (lambda text: None)
    started = time.perf_counter()
    plan = PLANNER_METHODS[method].compute(model, remaining, initial_soc, final_soc, log, soc_points)
    log(f"{method}: cost {plan.predicted_cost_eur:.4f} EUR, fuel {plan.predicted_fuel_kg:.3f} kg, "
        f"{time.perf_counter() - started:.2f} s")
    return plan


def _log_clipped(inputs, log):
    for k in inputs.clipped:
        log(f"segment {k} at {inputs.positions_m[k]:.0f} m: demand clipped to the powertrain's capability")
