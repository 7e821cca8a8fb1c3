"""phev_planner: route fit (Eq. 18), convex programs (Table 2), DP (Eq. 17), plans."""

import itertools
import math

import numpy as np
import pytest

from conftest import BAGS
from phev_core.errors import InputError
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, fit_quasi_static_model
from phev_core.scenario import load_scenario
from phev_core.trip import Trip
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_planner.convex import ConvexPlanner
from phev_planner.dp import DPProblem
from phev_core.plan import load_plan, plan_from_msg
from phev_core.route_model import RouteModel
from phev_planner.methods import compute_plan
from phev_planner.route_fitting import fit_pwl, fit_route


@pytest.fixture(scope='module')
def model():
    return fit_quasi_static_model(load_vehicle(default_vehicle_path()))


@pytest.fixture(scope='module')
def hilly():
    scenario = load_scenario(BAGS / 'hilly_cd' / 'scenario.yaml')
    return scenario, fit_route([read_trip_bag(b) for b in scenario.training], scenario.route_id)


def test_pwl_fit_recovers_known_breakpoints_within_the_noise():
    rng = np.random.default_rng(3)
    p, n = 10, 30
    grid = np.linspace(0.0, 3000.0, p * n + 1)
    truth = np.cumsum(np.concatenate(([10.0], rng.uniform(-3, 3, n))))   # breakpoint values
    profile = np.interp(grid, grid[::p], truth)
    sigma = 0.5
    samples = profile + rng.normal(0.0, sigma, (5, len(grid)))
    values, fitted = fit_pwl(grid, p, n, samples, eps=0.001)
    # each breakpoint is pinned by ~2 p Q noisy samples: error well within sigma
    assert np.max(np.abs(values - truth)) < sigma
    assert np.sqrt(np.mean((fitted - profile) ** 2)) < 0.3 * sigma


def test_route_fit_aligns_trips_of_different_lengths():
    rng = np.random.default_rng(5)
    trips = []
    for q, stretch in enumerate((1.0, 1.002, 0.998)):       # +-20 m on 10 km
        speed = 15.0 * stretch
        time = np.arange(0.0, 10000.0 / 15.0 + 1)
        distance = speed * time
        altitude = 100.0 + 0.02 * np.clip(distance / stretch - 4000.0, 0.0, 2000.0) + rng.normal(0, 1.0, len(time))
        trips.append(Trip(f't{q}', time, np.full(len(time), speed), np.full(len(time), 57.7),
                          np.full(len(time), 11.9), altitude))
    fit = fit_route(trips, 'synthetic')
    model = fit.model
    assert model.boundaries_m[-1] == pytest.approx(np.median([t.length_m for t in trips]))
    assert model.boundary_altitude[0] == pytest.approx(100.0, abs=1.0)
    assert model.boundary_altitude[-1] == pytest.approx(140.0, abs=1.0)
    ramp = (model.boundaries_m[:-1] > 4200) & (model.boundaries_m[1:] < 5800)
    assert np.mean(np.tan(model.grade[ramp])) == pytest.approx(0.02, abs=0.002)
    assert np.max(np.abs(np.tan(model.grade[model.boundaries_m[1:] < 3800]))) < 0.01   # flat stays flat


def test_route_fit_on_real_trips_and_bad_trip_sets(hilly):
    scenario, fit = hilly
    assert 1.0 < fit.speed_rms < 3.0 and 1.0 < fit.altitude_rms < 6.0    # trip-to-trip spread
    assert fit.model.segments == 142 and np.all(fit.model.travel_time > 0)
    with pytest.raises(InputError, match='at least one usable trip'):
        fit_route([], 'empty')
    other = read_trip_bag(BAGS / 'expressway_ab' / 'trip_026')
    with pytest.raises(InputError, match='trips of different routes'):
        fit_route([read_trip_bag(scenario.training[0]), other], 'mixed')


def test_eq15_is_eqs_8_to_11_for_the_energy_state(model):
    v = model.vehicle
    n, q, r, v_nom = v.cells_in_series, v.cell_capacity_c, v.cell_resistance, v.cell_nominal_voltage
    for x, power in ((0.4, 20e3), (0.7, -25e3), (0.3, 60e3)):
        ocv = model.a0 * x + model.a1
        current = (ocv - math.sqrt(ocv ** 2 - 4 * r * power / n)) / (2 * r)           # Eq. 10
        energy = n * q * ocv ** 2 / v_nom                                                # Eq. 14
        chain_rule = 2 * n * q * ocv * model.a0 / v_nom * (-current / q)                 # dE/dx * Eq. 11
        eq15 = -model.a0 / (r * q) * (energy - math.sqrt(energy * (energy - 4 * r * q * power / v_nom)))
        assert eq15 == pytest.approx(chain_rule, rel=1e-9)
        inside = energy - n * r * q * power / v_nom      # the printed n_c factor instead of 4
        if inside < 0:
            continue                                      # no real root at all: clearly not it
        printed = -model.a0 / (r * q) * (energy - math.sqrt(energy * inside))
        assert abs(printed - chain_rule) > 0.5 * abs(chain_rule)


def test_convex_programs_and_their_duals(model, hilly):
    scenario, fit = hilly
    results = {}
    for method in ('detailed', 'simplified'):
        planner = ConvexPlanner(model, fit.model, scenario.initial_soc, scenario.final_soc, method)
        # O(N) non-zeros: the data of the canonicalised problem grows linearly with the route
        data, _, _ = planner.problem.get_problem_data(solver='CLARABEL')
        assert data['A'].nnz < 60 * planner.inputs.count
        results[method] = planner.optimise_threshold()
        assert results[method].status == 'optimal'
        assert results[method].soc[0] == pytest.approx(scenario.initial_soc, abs=1e-6)
        assert results[method].soc[-1] >= scenario.final_soc - 1e-6
        assert len(results[method].solves) >= 8
    detailed, simplified = results['detailed'], results['simplified']
    # the two references nearly overlap (the paper: almost overlapping, detailed slightly higher)
    assert np.max(np.abs(detailed.soc - simplified.soc)) < 0.03
    assert detailed.lambda0 < 0 and simplified.lambda0 < 0


def test_dp_equals_brute_force_on_a_tiny_problem(model):
    route = RouteModel('tiny', np.array([0.0, 200.0, 400.0, 600.0]), np.array([10.0, 14.0, 14.0, 8.0]),
                       np.array([100.0, 103.0, 104.0, 102.0]))
    dp = DPProblem(model, route, 0.305, 0.30, soc_points=3001, torque_levels=3)
    solution = dp.solve()
    c = dp.controls
    best = math.inf
    for sequence in itertools.product(range(dp.controls_per_stage), repeat=3):
        rows = np.arange(3)
        pick = np.array(sequence)
        if not np.all(c['feasible'][rows, pick]):
            continue
        cost, _ = dp.evaluate(c['on'][rows, pick] > 0, c['gear'][rows, pick], c['engine_torque'][rows, pick],
                              c['motor_torque'][rows, pick])
        best = min(best, cost)
    assert math.isfinite(best)
    assert solution.forward_cost_eur == pytest.approx(best, abs=1e-6)
    assert solution.cost_eur == pytest.approx(best, abs=2e-4)        # grid interpolation of J
    # the engine state is DP state: arriving with the engine running is worth at most one start
    layers = solution.cost_to_go_by_engine_state.astype(float)
    reachable = layers.max(axis=1) < 1e6
    difference = (layers[:, 0] - layers[:, 1])[reachable]
    assert dp.start_cost == pytest.approx(FUEL_PRICE_EUR_PER_KG * model.start_fuel_kg) and dp.start_cost > 1e-3
    assert np.all(difference >= -1e-6) and np.all(difference <= dp.start_cost + 1e-6) and difference.max() > 0


def test_dp_is_not_above_the_convex_controls_and_agrees_with_lambda0(model, hilly):
    scenario, fit = hilly
    dp = DPProblem(model, fit.model, scenario.initial_soc, scenario.final_soc)
    solution = dp.solve()
    coarse = DPProblem(model, fit.model, scenario.initial_soc, scenario.final_soc, soc_points=200).solve()
    grid_error = abs(coarse.forward_cost_eur - solution.forward_cost_eur)       # discretisation estimate
    convex = ConvexPlanner(model, fit.model, scenario.initial_soc, scenario.final_soc, 'detailed').optimise_threshold()
    evaluated, soc = dp.evaluate(convex.engine_on, convex.gear, convex.engine_torque, convex.motor_torque)
    assert math.isfinite(evaluated)
    assert solution.forward_cost_eur <= evaluated + grid_error + 1e-3
    slope = np.gradient(solution.cost_to_go[0].astype(float), dp.grid)
    dj_dx = float(np.interp(scenario.initial_soc, dp.grid, slope))
    assert dj_dx < 0 and 0.7 < convex.lambda0 / dj_dx < 1.3
    assert solution.cost_to_go.dtype == np.float32 and solution.cost_to_go.shape == (fit.model.segments + 1, 400)


def test_unreachable_final_soc_and_overdemanding_segment(model, hilly):
    scenario, fit = hilly
    with pytest.raises(InputError, match='final_soc = 0.89: detailed convex program is infeasible'):
        compute_plan(model, fit.model, 0.31, 0.89, 'detailed')
    short = RouteModel('short', np.array([0.0, 200.0, 400.0]), np.array([10.0, 10.0, 10.0]), np.zeros(3))
    with pytest.raises(InputError, match=r'initial_soc = 0.3: dp: final SoC 0.8 cannot be reached from 0.3'):
        compute_plan(model, short, 0.3, 0.8, 'dp', soc_points=100)
    steep = RouteModel('steep', np.array([0.0, 100.0, 200.0]), np.array([0.0, 30.0, 30.0]),
                       np.array([0.0, 0.0, 0.0]))
    with pytest.raises(InputError, match=r"segment 0 at 0 m = .*exceeds the powertrain"):
        compute_plan(model, steep, 0.5, 0.3, 'simplified')


def test_plan_message_and_bag_round_trip(model, hilly, tmp_path):
    from phev_msgs.msg import DischargePlan

    scenario, fit = hilly
    for method in ('simplified', 'dp'):
        plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method, soc_points=100)
        plan.stamp_ns = 1_700_000_000_123_456_789
        back = plan_from_msg(plan.to_msg(DischargePlan))
        loaded = load_plan(plan.save(tmp_path / method))
        for other in (back, loaded):
            assert other.method == method and other.route_id == 'hilly_cd' and other.stamp_ns == plan.stamp_ns
            np.testing.assert_allclose(other.route.boundaries_m, plan.route.boundaries_m)
            np.testing.assert_allclose(other.route.travel_time, plan.route.travel_time)
            np.testing.assert_allclose(other.soc_reference, plan.soc_reference)
            np.testing.assert_array_equal(other.cost_to_go, plan.cost_to_go)
            assert other.lambda0 == plan.lambda0
    with pytest.raises(InputError, match='exists already'):
        plan.save(tmp_path / 'dp')


def test_the_hindsight_bound_is_a_bound_on_a_real_trip_segment(model):
    """The DP on 600 s of a real trip as driven: final SoC at or above x_f, and no control
    sequence of the same problem does better (checked against driving it as a conventional
    car: the engine on wherever it can run, the motor torque nearest zero)."""
    from phev_core.trip import trip_segment
    from phev_planner.hindsight import driven_route, hindsight_bound
    from phev_planner.segments import segment_inputs

    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 600.0)
    bound = hindsight_bound(model, trip, 0.34, 0.30)
    assert bound.stages == 600 and bound.final_soc >= 0.30 - 1e-6
    route = driven_route(trip)
    assert route.boundaries_m[-1] == pytest.approx(float(np.trapezoid(trip.speed_mps, trip.time_s)), rel=0.01)
    problem = DPProblem(model, route, 0.34, 0.30, soc_points=2001, margin=0.0, soc_range=(0.28, 0.39),
                        inputs=segment_inputs(route, model, tolerance=np.inf))
    c = problem.controls
    rows = np.arange(problem.inputs.count)
    closeness = np.where(c['feasible'] & (c['on'] > 0), np.abs(c['motor_torque']), np.inf)
    conventional = np.where(np.isfinite(closeness.min(axis=1)), np.argmin(closeness, axis=1), 0)
    cost, soc = problem.evaluate(c['on'][rows, conventional] > 0, c['gear'][rows, conventional],
                                 c['engine_torque'][rows, conventional], c['motor_torque'][rows, conventional])
    assert math.isfinite(cost) and bound.cost_eur <= cost
    assert bound.fuel_kg < 0.8 * float(np.sum(problem.inputs.time * c['fuel_rate'][rows, conventional]))


def test_the_route_fit_keeps_each_trips_own_fit_closer_to_that_trip(hilly):
    """RouteModel.trip_speeds (for the DP over the trips' demands): one Eq. 18 fit per
    training trip on the route's segments, each nearer its own trip's speed samples (RMS on
    the 10 m grid, the fit read as the piecewise-linear profile it is) than the joint fit;
    and the route's remainder keeps them, cut at the same boundary."""
    scenario, fit = hilly
    model = fit.model
    assert model.trip_speeds.shape == (len(scenario.training), model.segments + 1)
    joint = np.interp(fit.grid_m, model.boundaries_m, model.boundary_speed)
    for samples, own in zip(fit.speed_samples, model.trip_speeds):
        mine = np.interp(fit.grid_m, model.boundaries_m, own)
        assert np.sqrt(np.mean((samples - mine) ** 2)) < 0.8 * np.sqrt(np.mean((samples - joint) ** 2))
    rest = model.remaining(5000.0)
    start = model.segments + 1 - len(rest.boundaries_m)
    assert np.array_equal(rest.trip_speeds, model.trip_speeds[:, start:])
    assert [r.boundary_speed.tolist() for r in rest.trip_routes()] == model.trip_speeds[:, start:].tolist()


def test_the_dp_over_the_trips_demands_plans_from_a_fitted_route_only(model, hilly):
    """'dp_expected': from one trip the DP over its demand is the plain DP (the same J to the
    bit); from the route's three trips a different, followable cost-to-go with message id 3
    that round-trips through DischargePlan; a route with no trips' speeds (a plan's own,
    read from its message) is refused naming the method."""
    from phev_ecms.equivalence import LAWS, plan_refusal
    from phev_planner.route_fitting import fit_route as fit

    scenario, route_fit = hilly
    one = fit([read_trip_bag(scenario.training[0])], scenario.route_id).model
    plain, expected = (compute_plan(model, one, scenario.initial_soc, scenario.final_soc, m) for m in ('dp',
                                                                                                       'dp_expected'))
    assert np.array_equal(plain.cost_to_go, expected.cost_to_go) and np.array_equal(plain.soc_reference,
                                                                                   expected.soc_reference)
    three = compute_plan(model, route_fit.model, scenario.initial_soc, scenario.final_soc, 'dp_expected')
    mean_route = compute_plan(model, route_fit.model, scenario.initial_soc, scenario.final_soc, 'dp')
    assert three.method == 'dp_expected' and three.cost_to_go.shape == mean_route.cost_to_go.shape
    assert np.max(np.abs(three.cost_to_go - mean_route.cost_to_go)) > 1e-3           # the spread priced
    assert abs(three.lambda0 / mean_route.lambda0 - 1.0) < 0.1                       # the same price, near enough
    from phev_msgs.msg import DischargePlan

    msg = three.to_msg(DischargePlan)
    assert msg.method == DischargePlan.METHOD_DP_EXPECTED == 3
    back = plan_from_msg(msg, (0.0, 1.0))
    assert back.method == 'dp_expected' and np.array_equal(back.cost_to_go, three.cost_to_go)
    for law in ('cost_to_go', 'cost_to_go_pi'):
        assert plan_refusal(LAWS[law], back) is None
    assert 'calibrat' in plan_refusal(LAWS['cost_to_go_calibrated'], back)          # until calibrated
    with pytest.raises(InputError, match="dp_expected.*needs the training trips' speeds"):
        compute_plan(model, back.route, scenario.initial_soc, scenario.final_soc, 'dp_expected')
    # a fit without the per-trip fits (what commute and fleet_plan make when no dp_expected
    # plan is asked for) is the same joint fit, and is refused the same way
    lean = fit([read_trip_bag(bag) for bag in scenario.training], scenario.route_id, per_trip=False).model
    assert lean.trip_speeds is None and np.array_equal(lean.boundary_speed, route_fit.model.boundary_speed)
    with pytest.raises(InputError, match="dp_expected.*needs the training trips' speeds"):
        compute_plan(model, lean, scenario.initial_soc, scenario.final_soc, 'dp_expected')
