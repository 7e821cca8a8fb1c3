"""The engine decision with a preview (phev_planner.preview), the decomposition's
relaxation of the ECMS: its whole-trip DP against brute-force enumeration of every engine
sequence, a horizon beyond the trip equal to the whole trip, and a real trip's decisions
landing near the bound when replayed in the plant."""

import itertools

import numpy as np
import pytest

from conftest import BAGS
from phev_planner.preview import StageOptions, preview_decisions


def hand_options(seed=3, stages=10):
    """Two engine-off and three engine-on controls per stage with random fuel and currents."""
    rng = np.random.default_rng(seed)
    on = np.array([False, False, True, True, True])
    fuel = np.where(on, rng.uniform(0.002, 0.006, (stages, 5)), 0.0)
    current = np.where(on, rng.uniform(-40.0, 20.0, (stages, 5)), rng.uniform(10.0, 80.0, (stages, 5)))
    torque = np.where(on, rng.uniform(20.0, 100.0, (stages, 5)), 0.0)
    return StageOptions(fuel, current, on, torque, np.zeros((stages, 5), bool), np.ones(stages), 18000.0, 0.003)


def sequence_cost(options, lam, engine_on):
    """The objective by hand: per stage the cheapest control of the chosen engine state,
    fuel + (-lam) dt I / Q, plus the start cost per off-to-on switch (off before the first)."""
    weight = -lam * options.stage_s[:, None] / options.capacity_c
    cost = options.fuel_cost + weight * options.current
    total, before = 0.0, False
    for k, on in enumerate(engine_on):
        total += cost[k, options.engine_on == on].min() + (options.start_cost if on and not before else 0.0)
        before = on
    return total


@pytest.mark.parametrize('lam', [-2.0, -5.0, -9.0])
def test_the_whole_trip_dp_is_the_cheapest_engine_sequence(lam):
    options = hand_options()
    engine_on, torque, _ = preview_decisions(options, lam, horizon=0)
    best = min(itertools.product((False, True), repeat=10), key=lambda seq: sequence_cost(options, lam, seq))
    assert sequence_cost(options, lam, engine_on) == pytest.approx(sequence_cost(options, lam, best), abs=1e-12)
    # a preview longer than the trip is the whole trip; the torques are those of the chosen controls
    assert np.array_equal(preview_decisions(options, lam, horizon=50)[0], engine_on)
    assert np.all(torque[engine_on] > 0.0) and np.all(torque[~engine_on] == 0.0)


def test_a_one_stage_preview_runs_the_engine_where_a_stage_pays_for_the_start():
    options = hand_options(seed=5)
    lam = -5.0
    engine_on, _, _ = preview_decisions(options, lam, horizon=1)
    weight = -lam / options.capacity_c
    cost = options.fuel_cost + weight * options.current
    before = False
    for k, on in enumerate(engine_on):
        run = cost[k, options.engine_on].min() + (0.0 if before else options.start_cost)
        assert on == (run < cost[k, ~options.engine_on].min())
        before = on


def test_a_thirty_second_preview_replayed_in_the_plant_comes_near_the_bound():
    """hilly_cd trip_024 (15 min, x0 0.40 to x_f 0.30, the shipped scenario): the preview's
    decisions at the price that lands them (the oracle's search) replayed in the plant land
    on x_f and burn within 3 % of the bound, charge-balanced; the bound stays below (0.5 %
    slack)."""
    from phev_comparison.yardsticks import plant_bound
    from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig, simulate
    from phev_plant_sim.replay import ReplayController, gear_schedule
    from phev_planner.preview import stage_options

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    v = model.vehicle
    trip = read_trip_bag(BAGS / 'hilly_cd' / 'trip_024')
    config = PlantConfig(initial_soc=0.40)
    options = stage_options(model, trip, 0.40, 0.30, gear_schedule(v, trip, config))
    found = constant_lambda_oracle(lambda law: simulate(
        v, trip, ReplayController(v, *preview_decisions(options, law.lambda0, 30)), config), 0.30, 'segment')
    assert found.within_tolerance
    bound = plant_bound(model, trip, 0.40, 0.30, config)
    at_xf = lambda fuel, soc: fuel_at_target(fuel, soc, 0.30, kg_per_unit_soc(-5.41))
    preview, limit = at_xf(found.fuel_kg, found.final_soc), at_xf(bound.fuel_kg, bound.final_soc)
    assert limit <= 1.005 * preview and preview <= 1.03 * limit, (preview, limit)


def test_the_prediction_of_a_steady_drive_is_the_drive_itself():
    """A car at 20 m/s on the flat, on a route model of 20 m/s on the flat: every predicted
    stage is the stage the car drives (the same demand, so the same cheapest fuel cost and
    cell current of each engine state), and the decisions with the prediction are those
    with the true preview."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.route_model import RouteModel
    from phev_core.trip import Trip
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig
    from phev_plant_sim.replay import gear_schedule
    from phev_planner.preview import predicted_stages, stage_options

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    time = np.arange(121, dtype=float)
    n = time.size
    trip = Trip('steady', time, np.full(n, 20.0), np.full(n, 57.7), np.full(n, 11.97), np.full(n, 100.0))
    boundaries = np.arange(0.0, 2500.0, 100.0)
    route = RouteModel('steady', boundaries, np.full(boundaries.size, 20.0), np.full(boundaries.size, 100.0))
    gears = gear_schedule(model.vehicle, trip)
    options = stage_options(model, trip, 0.6, 0.3, gears)
    config = PlantConfig()
    predicted = predicted_stages(model, route, trip, 0.6, 0.3, 10, gears,
                                 (config.upshift_speed, config.downshift_speed),
                                 torque_levels=32)
    assert predicted.fuel_cost.shape[0] == options.fuel_cost.shape[0] * 9
    lam = -5.0
    weight = -lam / options.capacity_c
    cost = lambda fuel, current: np.where(np.isnan(current), np.inf, fuel + weight * np.nan_to_num(current))
    actual, future = cost(options.fuel_cost, options.current), cost(predicted.fuel_cost, predicted.current)
    on = options.engine_on
    for layer in (on, ~on):
        steady = actual[60, layer].min()
        assert future[:, layer].min(axis=1) == pytest.approx(np.full(future.shape[0], steady), rel=1e-9)
    assert np.array_equal(preview_decisions(options, lam, predicted=predicted)[0],
                          preview_decisions(options, lam, horizon=10)[0][:len(options.stage_s)])


def test_a_prediction_told_the_trip_s_speed_and_grade_is_the_trip_itself():
    """The decomposition's rows with parts of the prediction known: told the trip's own speed
    and grade, every predicted stage of a real hilly segment is the stage the car then
    drives (on a route model that is wrong in both, 25 m/s on the flat), so its engine-off
    layer costs what the trip's own stage costs (the gear aside, which the off layer never
    reads); told the speed only, the flat route model's grade makes the climb cheaper.
    A part the prediction has not is named."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.route_model import RouteModel
    from phev_core.trip import trip_segment
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig
    from phev_plant_sim.replay import gear_schedule
    from phev_planner.preview import predicted_stages, stage_options

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 120.0)
    boundaries = np.arange(0.0, 5000.0, 100.0)
    route = RouteModel('wrong', boundaries, np.full(boundaries.size, 25.0), np.full(boundaries.size, 100.0))
    gears = gear_schedule(model.vehicle, trip)
    options = stage_options(model, trip, 0.6, 0.3, gears)
    config = PlantConfig()
    shifts = (config.upshift_speed, config.downshift_speed)
    horizon = 10
    lam = -5.0
    weight = -lam / options.capacity_c
    off = ~options.engine_on
    cheapest_off = lambda fuel, current: np.where(np.isnan(current), np.inf,
                                                  fuel + weight * np.nan_to_num(current))[:, off].min(axis=1)
    actual = cheapest_off(options.fuel_cost, options.current)
    n = actual.size
    rows = lambda stages: cheapest_off(stages.fuel_cost, stages.current).reshape(n, horizon - 1)
    known = rows(predicted_stages(model, route, trip, 0.6, 0.3, horizon, gears, shifts, torque_levels=32,
                                  known=('speed', 'grade')))
    speed_only = rows(predicted_stages(model, route, trip, 0.6, 0.3, horizon, gears, shifts, torque_levels=32,
                                       known=('speed',)))
    compared = 0
    for k in range(n):
        for j in range(1, horizon):
            if k + j < n and np.isfinite(actual[k + j]):
                assert known[k, j - 1] == pytest.approx(actual[k + j], rel=1e-9, abs=1e-12), (k, j)
                compared += 1
    assert compared > 500
    climbing = np.mean(np.diff(trip.altitude_m)) > 0
    both = np.isfinite(known) & np.isfinite(speed_only)
    gap = np.mean(known[both] - speed_only[both])
    assert (gap > 0) == climbing and abs(gap) > 0
    with pytest.raises(ValueError, match=r"known = \['traffic'\]: expected 'speed' and/or 'grade'"):
        predicted_stages(model, route, trip, 0.6, 0.3, horizon, gears, shifts, known=('speed', 'traffic'))


def test_the_predicted_speed_keeps_the_car_s_acceleration_for_the_persistence_then_settles():
    """By hand, at 10 m/s accelerating at 1 m/s^2 on a route model at 15 m/s, settle 10 s:
    persisting 2 s, 11 and 12 m/s after 1 and 2 s, then 15 - 3 exp(-0.1) = 12.2855 m/s;
    without persistence 15 - 5 exp(-0.1) = 10.4758 m/s after 1 s. Braking at 4 m/s^2 from
    6 m/s with a 3 s persistence stops the car (speeds never negative)."""
    from phev_planner.preview import predicted_speeds

    at_15 = lambda position: np.full_like(position, 15.0)
    speeds, positions = predicted_speeds(np.array([10.0]), np.array([1.0]), np.array([0.0]), at_15, 3, 10.0, 2.0)
    assert speeds[0] == pytest.approx([10.0, 11.0, 12.0, 15.0 - 3.0 * np.exp(-0.1)], abs=1e-12)
    assert positions[0, 1:] == pytest.approx(np.cumsum(0.5 * (speeds[0, 1:] + speeds[0, :-1])), abs=1e-12)
    speeds, _ = predicted_speeds(np.array([10.0]), np.array([1.0]), np.array([0.0]), at_15, 1, 10.0, 0.0)
    assert speeds[0, 1] == pytest.approx(15.0 - 5.0 * np.exp(-0.1), abs=1e-12)
    at_6 = lambda position: np.full_like(position, 6.0)
    speeds, _ = predicted_speeds(np.array([6.0]), np.array([-4.0]), np.array([0.0]), at_6, 3, 10.0, 3.0)
    assert speeds[0] == pytest.approx([6.0, 2.0, 0.0, 0.0], abs=1e-12)
