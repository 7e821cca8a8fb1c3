"""phev_ecms: the Eq. 19 minimiser, its limits, and the three laws in closed loop."""

import random

import numpy as np
import pytest

from conftest import BAGS
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, fit_quasi_static_model
from phev_core.scenario import load_scenario
from phev_core.trip import Trip
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.controller import EcmsController
from phev_ecms.ecms import ECMS
from phev_ecms.equivalence import CDCSLaw, CostToGoCalibratedLaw, CostToGoLaw, CostToGoPILaw, SoCReferenceLaw
from phev_planner.methods import compute_plan
from phev_planner.route_fitting import fit_route
from phev_plant_sim.plant import PlantConfig, simulate


@pytest.fixture(scope='module')
def model():
    return fit_quasi_static_model(load_vehicle(default_vehicle_path()))


def grid_search(model, demand, motor_speed, gear, soc, lam, h=0.01, points=20001):
    """Eq. 19 (engine on) by brute force over the engine torque, from the vectorised model."""
    v = model.vehicle
    ratio, gain = v.gear_ratios[gear - 1], v.gear_ratios[gear - 1] * v.gear_efficiencies[gear - 1]
    engine_speed = max(motor_speed * ratio, v.engine_idle_speed)
    engine = np.linspace(0.0, float(model.engine_max_torque(engine_speed)), points)
    eta_f = v.final_drive_efficiency if demand >= 0 else 1 / v.final_drive_efficiency
    motor = demand / (eta_f * v.final_drive_ratio) - gain * engine
    t_min, t_max = model.motor_torque_limits(motor_speed)
    power = model.battery_power(model.motor_power(motor_speed, motor))
    current = model.cell_current(power, soc)
    ok = (motor >= t_min) & (motor <= t_max) & np.isfinite(current) & (current <= v.cell_current_max) \
        & (current >= v.cell_current_min)
    cost = FUEL_PRICE_EUR_PER_KG * h * model.fuel_rate(engine_speed, engine) - lam * h * current / v.cell_capacity_c
    cost = np.where(ok, cost, np.inf)
    best = int(np.argmin(cost))
    return engine[best], cost[best], engine[1] - engine[0]


def test_minimiser_matches_a_dense_grid_search(model):
    ecms = ECMS(model)
    rng = random.Random(11)
    checked = 0
    while checked < 200:
        gear = rng.randint(1, 5)
        motor_speed = rng.uniform(60.0, 450.0)
        engine_speed = motor_speed * model.vehicle.gear_ratios[gear - 1]
        if not model.vehicle.engine_idle_speed <= engine_speed <= 500.0:
            continue
        demand, soc, lam = rng.uniform(-300.0, 2500.0), rng.uniform(0.3, 0.85), rng.uniform(-9.0, -0.5)
        split = ecms.best_split(demand, motor_speed, gear, soc, lam, True)
        if not split.feasible:
            continue
        engine, cost, step = grid_search(model, demand, motor_speed, gear, soc, lam)
        assert np.isfinite(cost)
        # within one grid step of the grid's minimiser, and never worse than the grid by more
        # than the grid's own resolution error (cost is convex, so the gap is second order)
        assert abs(split.engine_torque - engine) <= max(2 * step, 0.05)
        assert split.cost <= cost + 1e-9 * abs(cost) + 1e-12
        checked += 1


def test_braking_regenerates_and_lambda_extremes(model):
    ecms = ECMS(model)
    off = ecms.best_split(-800.0, 250.0, 4, 0.5, -4.0, False)
    assert off.motor_torque < 0 and off.cost < 0          # charge recovered: negative cost
    # lambda = 0: electricity is free, the motor drives alone where it can
    engine_on, engine, motor = ECMS(model).step(0.0, 600.0, 250.0, 4, 0.6, 0.0)
    assert not engine_on and engine == 0.0 and motor > 0
    # very negative lambda: charge is dear, the engine runs and charges the battery
    engine_on, engine, motor = ECMS(model).step(0.0, 300.0, 250.0, 4, 0.6, -30.0)
    assert engine_on and engine > 50.0 and motor < 0
    # a demand beyond the motor switches the engine on at once, between decisions too
    ecms = ECMS(model)
    ecms.step(0.0, 100.0, 250.0, 4, 0.6, -1.0)
    engine_on, _, _ = ecms.step(0.5, 2400.0, 250.0, 4, 0.6, -1.0)
    assert engine_on


def test_engine_decision_is_held_for_two_seconds(model):
    ecms = ECMS(model)
    states = [ecms.step(k * 0.01, 300.0 if k < 50 else 300.0, 250.0, 4, 0.6, -30.0 if k < 50 else 0.0)[0]
              for k in range(400)]
    assert all(states[:200]) and not any(states[200:])    # decided at t = 0 and t = 2 s only


def short_trip(trip, distance_m):
    keep = trip.distance_m <= distance_m
    return Trip(trip.name, trip.time_s[keep], trip.speed_mps[keep], trip.latitude_deg[keep],
                trip.longitude_deg[keep], trip.altitude_m[keep])


@pytest.fixture(scope='module')
def short_route(model):
    scenario = load_scenario(BAGS / 'hilly_cd' / 'scenario.yaml')
    trips = [short_trip(read_trip_bag(bag), 4000.0) for bag in scenario.training]
    route = fit_route(trips, 'hilly_cd_4km').model
    validation = short_trip(read_trip_bag(scenario.validation[0]), 4000.0)
    return route, validation, 0.34, 0.30


def closed_loop(model, trip, law, initial_soc):
    controller = EcmsController(ECMS(model), law)
    return simulate(model.vehicle, trip, controller, PlantConfig(initial_soc=initial_soc), trace_every=100)


def distance_from_reference(result, law):
    """Largest |SoC - the law's reference| along a closed-loop trace."""
    soc, position = np.array(result.trace['soc']), np.array(result.trace['position_m'])
    return float(np.max(np.abs(soc - np.array([law.reference_at(z) for z in position]))))


def test_soc_reference_law_tracks_its_reference(model, short_route):
    route, trip, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'detailed')
    law = SoCReferenceLaw(plan, kp=300.0, ki=0.3)
    result = closed_loop(model, trip, law, x0)
    assert distance_from_reference(result, law) < 0.02        # band: 2 % SoC
    assert abs(result.final_soc - xf) < 0.015


def test_the_calibrated_dp_law_does_not_smooth_the_final_ramp_into_the_soc_above_x_f(model, short_route):
    """A cost-to-go by hand: at every stage J = 0.05 - (x - x_c) above the grid point x_c
    (charge worth 1 EUR per unit SoC) and a ramp of 50 EUR per unit SoC below it. Central
    differences give -1 everywhere but at x_c, where they give (-1 - 50) / 2 = -25.5. The
    5-point average two grid points above x_c takes in that point: the paper's law (clip at
    -50 after smoothing) prices (-25.5 - 4) / 5 = -5.9 there; the calibrated law clips at
    its floor f = 1.5 lambda0 first, (f - 4) / 5, then its price scale; from three points
    above x_c both are -1 (times the scale)."""
    from phev_core.plan import PlanCalibration

    route, _, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'dp')
    grid = np.asarray(plan.soc_grid, float)
    c = int(np.searchsorted(grid, xf))
    above, below = -(grid - grid[c]), -50.0 * (grid - grid[c])
    plan.cost_to_go = np.tile(0.05 + np.where(grid >= grid[c], above, below), (len(plan.cost_to_go), 1))
    approx = lambda value: pytest.approx(value, rel=1e-4)     # J as the plan keeps it: float32
    paper = CostToGoLaw(plan)
    assert paper.slope[-1, c + 2] == approx((-25.5 - 4.0) / 5.0)
    assert paper.slope[-1, c + 3] == approx(-1.0)
    scale = 1.2
    calibrated = CostToGoCalibratedLaw(plan, PlanCalibration(2, scale, 5.0, 1000.0, 0.0, 0.0, 0.0, 0.0))
    floor = 1.5 * plan.lambda0
    assert -7.5 < floor < -6.5           # the paper's route: lambda0 about -4.7
    assert calibrated.slope[-1, c + 2] == approx((floor - 4.0) / 5.0)
    assert calibrated.slope[-1, c + 3] == approx(-1.0)
    positions, _, _, priced = calibrated._data(plan)['slope']
    assert priced[-1, c + 2] == approx(scale * (floor - 4.0) / 5.0)


def test_cost_to_go_law_ends_near_the_final_soc(model, short_route):
    route, trip, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'dp')
    result = closed_loop(model, trip, CostToGoLaw(plan), x0)
    assert abs(result.final_soc - xf) < 0.03
    assert result.fuel_kg > 0 and result.speed_rms_error_mps * 3.6 < 1.0


def test_cost_to_go_pi_law_follows_the_dp_trajectory(model, short_route):
    """dJ/dx plus the PI on the DP's own optimal SoC trajectory: stays in a band around it
    and ends near x_f, with lambda never above dJ/dx when the SoC is below the trajectory."""
    route, trip, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'dp')
    law = CostToGoPILaw(plan, kp=600.0, ki=0.3)
    result = closed_loop(model, trip, law, x0)
    assert distance_from_reference(result, law) < 0.025
    assert abs(result.final_soc - xf) < 0.015
    below = CostToGoPILaw(plan, kp=600.0, ki=0.0)
    plain = CostToGoLaw(plan)
    z = float(route.boundaries_m[len(route.boundaries_m) // 2])
    x = float(below.reference_at(z)) - 0.02
    assert below(0.0, z, x) == pytest.approx(min(plain(0.0, z, x) - 600.0 * 0.02, 0.0))


def test_cdcs_depletes_to_the_switch_soc_and_holds_it(model, short_route):
    route, trip, x0, xf = short_route
    law = CDCSLaw(xf, -4.6, kp=300.0, ki=0.3)
    result = closed_loop(model, trip, law, x0)
    soc = np.array(result.trace['soc'])
    below = np.flatnonzero(soc <= xf + 0.025)
    assert below.size and below[0] < 0.6 * len(soc)      # depleted in the first part of the trip
    assert np.all(np.abs(soc[below[0]:] - (xf + 0.0125)) < 0.025)   # then held between x_f and x_s


def test_the_cdcs_baseline_does_not_move_with_a_plan(model, short_route):
    """Two plans whose lambda0 differ five-fold (-1.0 and -5.0, as on a 6 km and a 48 km
    route) give CDCS the same law: the vehicle's price of charge and the plans' x_f; the
    law's lambda in charge-sustaining operation starts from that price."""
    from dataclasses import replace

    from phev_ecms.equivalence import CHARGE_SUSTAINING_LAMBDA, LawSettings

    route, trip, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'detailed')
    cheap, dear = replace(plan, lambda0=-1.0), replace(plan, lambda0=-5.0)
    settings = LawSettings()
    laws = [CDCSLaw.from_plan(p, settings) for p in (cheap, dear)]
    assert np.array_equal(laws[0].law_data, laws[1].law_data)
    assert laws[0].lambda0 == CHARGE_SUSTAINING_LAMBDA and laws[0].final_soc == xf
    # at x_f on the trip's start, the PI's error is zero: lambda is the vehicle's price
    assert laws[0](0.0, 0.0, xf) == pytest.approx(CHARGE_SUSTAINING_LAMBDA)


def test_a_law_driven_on_a_second_trip_starts_it_afresh(model, short_route):
    """The compiled loop carries the law's state along a trip (route position, integral):
    a law driven again, in the plant library and in the library engine, gives the run a
    fresh law gives, not one that starts where the last trip ended."""
    from phev_comparison.library_engine import drive

    route, trip, x0, xf = short_route
    plan = compute_plan(model, route, x0, xf, 'detailed')
    law = SoCReferenceLaw(plan, kp=300.0, ki=0.3)
    fresh = closed_loop(model, trip, SoCReferenceLaw(plan, kp=300.0, ki=0.3), x0)
    first = closed_loop(model, trip, law, x0)
    assert law.route_position > 3000.0 and law.integral != 0.0       # where the first trip left it
    again = closed_loop(model, trip, law, x0)
    assert (again.fuel_kg, again.final_soc) == (first.fuel_kg, first.final_soc) == (fresh.fuel_kg, fresh.final_soc)
    config = PlantConfig(initial_soc=x0)
    engine_runs = [drive(model, trip, law, config, record=False).result for _ in range(2)]
    assert engine_runs[0].fuel_kg == engine_runs[1].fuel_kg and engine_runs[0].final_soc == engine_runs[1].final_soc
