"""The yardsticks of every comparison and the model they are read against: the hindsight
bound bounds every causal run, the constant-lambda oracle lands on x_f, and the planning
model books net charge as the plant does along the plant's own trajectories.

Every shipped validation trip is used. The bound and the oracle run on the full trips
where they are cheap (the real routes, 15-40 min) and on the first 20 minutes of the
synthetic 48 km commute from SoC 0.42 (so that x_f binds; its full trips are in `make run`
and `make bench`)."""

import dataclasses

import pytest

from conftest import BAGS
from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc
from phev_core.components import Motor
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.scenario import find_scenarios, load_scenario
from phev_core.trip import trip_segment
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.controller import EcmsController
from phev_ecms.ecms import ECMS
from phev_ecms.equivalence import CDCSLaw, LawSettings
from phev_ecms.oracle import ORACLE_TOLERANCE, ConstantLambdaLaw, constant_lambda_oracle
from phev_plant_sim.model_check import model_along_states
from phev_plant_sim.plant import PlantConfig, simulate
from phev_comparison.yardsticks import plant_bound

SEGMENT_S = 1200.0
# fuel per unit SoC for the charge correction: lambda = -5.2 EUR per unit SoC, inside the
# spread of the oracles' lambda* on the shipped routes (-5.2..-5.8)
KG_PER_SOC = kg_per_unit_soc(-5.2)


def validation_trips():
    cases = []
    for path in find_scenarios(BAGS):
        scenario = load_scenario(path)
        for bag in scenario.validation:
            cases.append((scenario.route_id, bag.name))
    return cases


@pytest.fixture(scope='module')
def model():
    return fit_quasi_static_model(load_vehicle(default_vehicle_path()))


@pytest.fixture(scope='module')
def bound_of(model):
    """The hindsight bound of a validation trip (route, trip name), computed once for the module:
    both bound tests read the same trips' bounds."""
    bounds = {}

    def bound(route, name):
        if (route, name) not in bounds:
            trip, scenario = trip_and_scenario(route, name)
            bounds[route, name] = plant_bound(model, trip, scenario.initial_soc, scenario.final_soc)
        return bounds[route, name]
    return bound


def trip_and_scenario(route, name):
    scenario = load_scenario(BAGS / route / 'scenario.yaml')
    trip = read_trip_bag(BAGS / route / name)
    if scenario.route_id == 'gothenburg_commute':
        trip = trip_segment(trip, SEGMENT_S)
        scenario = dataclasses.replace(scenario, initial_soc=0.42)
    return trip, scenario


def drive(model, trip, scenario, law, trace_every=0, controller=''):
    """``trip`` in the plant with the ECMS variant ``controller`` (phev_comparison.strategies.CONTROLLERS)."""
    from phev_comparison.run_spec import ecms_variant_settings

    period, preview = ecms_variant_settings(controller)
    return simulate(model.vehicle, trip, EcmsController(ECMS(model, decision_period_s=period, preview=preview), law),
                    PlantConfig(initial_soc=scenario.initial_soc), trace_every=trace_every)


def cdcs(scenario):
    settings = LawSettings(final_soc=scenario.final_soc)
    return CDCSLaw(scenario.final_soc, settings.lambda0, settings.kp, settings.ki)


@pytest.mark.parametrize('route, name', validation_trips())
def test_the_bound_is_below_cdcs_and_the_oracle_and_the_model_books_charge_as_the_plant(model, bound_of, route, name):
    trip, scenario = trip_and_scenario(route, name)
    x_f = scenario.final_soc
    at_target = lambda fuel, soc: fuel_at_target(fuel, soc, x_f, KG_PER_SOC)

    base = drive(model, trip, scenario, cdcs(scenario), trace_every=1)
    oracle = constant_lambda_oracle(lambda law: drive(model, trip, scenario, law), x_f, name)
    bound = bound_of(route, name)

    # the bound ends on x_f and burns no more than any causal run, charge-corrected (0.5 % slack)
    assert x_f <= bound.final_soc <= x_f + 0.002
    assert at_target(bound.fuel_kg, bound.final_soc) <= 1.005 * at_target(base.fuel_kg, base.final_soc)
    assert at_target(bound.fuel_kg, bound.final_soc) <= 1.005 * at_target(oracle.fuel_kg, oracle.final_soc)
    # a yardstick between the two: the oracle does not burn more than CDCS where it lands
    if oracle.within_tolerance:
        assert at_target(oracle.fuel_kg, oracle.final_soc) <= 1.005 * at_target(base.fuel_kg, base.final_soc)

    # the planning model along the plant's own trajectories, with CDCS and with the oracle's lambda*
    runs = {'cdcs': base, 'oracle': drive(model, trip, scenario, ConstantLambdaLaw(oracle.lambda_star), trace_every=1)}
    motor = Motor(model.vehicle, model.vehicle.motor_max_speed)
    for label, run in runs.items():
        fuel, model_drop, ah, plant_drop = model_along_states(model, motor, 0.01, run.trace)
        assert plant_drop == pytest.approx(scenario.initial_soc - run.final_soc, abs=1e-3)
        assert abs(model_drop - plant_drop) <= 0.003, (label, model_drop, plant_drop)
        assert ah == pytest.approx(run.ah_throughput, rel=0.01), label
        if run.fuel_kg > 0.01:
            assert fuel == pytest.approx(run.fuel_kg, rel=0.005), label


def test_the_oracle_lands_on_x_f_and_lambda_star_is_the_price_that_does(model):
    """hilly_dc trip_100: bisection to within ORACLE_TOLERANCE; a slightly cheaper price of
    charge ends lower, a slightly dearer one higher (the final SoC falls as lambda rises)."""
    trip, scenario = trip_and_scenario('hilly_dc', 'trip_100')
    run = lambda lam: drive(model, trip, scenario, ConstantLambdaLaw(lam))
    oracle = constant_lambda_oracle(lambda law: drive(model, trip, scenario, law), scenario.final_soc, 'trip_100')
    assert oracle.within_tolerance and abs(oracle.final_soc - scenario.final_soc) <= ORACLE_TOLERANCE
    assert run(oracle.lambda_star).final_soc == oracle.final_soc          # the run it reports is the run at lambda*
    assert run(oracle.lambda_star + 0.3).final_soc < oracle.final_soc < run(oracle.lambda_star - 0.3).final_soc
    assert -8.0 < oracle.lambda_star < -3.0 and oracle.runs <= 40


def test_the_oracle_takes_free_charge_when_the_trip_stays_electric(model):
    """A 5 min segment from SoC 0.85 cannot reach x_f = 0.30: lambda* = 0 (charge is free),
    the engine only where the motor alone cannot meet the demand (a few grams), flagged as
    not landing on x_f (it ends far above)."""
    trip, scenario = trip_and_scenario('hilly_cd', 'trip_024')
    segment = trip_segment(trip, 300.0)
    config = PlantConfig(initial_soc=0.85)
    oracle = constant_lambda_oracle(
        lambda law: simulate(model.vehicle, segment, EcmsController(ECMS(model), law), config), 0.30, 'seg')
    assert oracle.lambda_star == 0.0 and oracle.fuel_kg < 0.01 and oracle.final_soc > 0.7
    assert not oracle.within_tolerance and oracle.runs == 1


@pytest.mark.parametrize('route', ['hilly_cd', 'expressway_ab'])
def test_the_bound_is_below_every_precomputed_strategy(model, bound_of, route):
    """Plans from the training trips (all three methods, calibrated), every strategy of the comparison
    driven in the plant on both validation trips (the library loop, the nodes' code): the
    bound burns no more fuel at x_f than any run that ends within the tolerance of x_f."""
    from phev_comparison.strategies import RUN_STRATEGIES, TABLE3_STRATEGIES
    from phev_core.charge_balance import misses_target
    from phev_ecms.equivalence import LAWS
    from phev_planner.methods import PLANNER_METHODS, compute_plan
    from phev_planner.scenario_route import fit_scenario_route

    from phev_comparison.calibration import CalibrationSettings, calibrate_plan

    scenario, fit = fit_scenario_route(BAGS / route / 'scenario.yaml')
    training = [read_trip_bag(bag) for bag in scenario.training]
    # calibrated on the training trips (a coarse grid of scales: the bound must hold for any)
    plans = {method: calibrate_plan(model, compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc,
                                                        method), training, scenario.initial_soc,
                                    CalibrationSettings(price_scales=(1.0, 1.15, 1.3), refine_steps=()))[0]
             for method in PLANNER_METHODS}
    at_target = lambda fuel, soc: fuel_at_target(fuel, soc, scenario.final_soc,
                                                 kg_per_unit_soc(plans['detailed'].lambda0))
    settings = LawSettings(final_soc=scenario.final_soc)
    compared = 0
    for bag in scenario.validation:
        trip = read_trip_bag(bag)
        bound = bound_of(route, bag.name)
        limit = at_target(bound.fuel_kg, bound.final_soc)
        for name in TABLE3_STRATEGIES:
            strategy = RUN_STRATEGIES[name]
            run = drive(model, trip, scenario, LAWS[strategy.law].from_plan(plans[strategy.plan_method], settings),
                        controller=strategy.controller)
            if misses_target(run.final_soc, scenario.final_soc):
                continue
            compared += 1
            assert limit <= 1.005 * at_target(run.fuel_kg, run.final_soc), (bag.name, name)
    assert compared >= 10
