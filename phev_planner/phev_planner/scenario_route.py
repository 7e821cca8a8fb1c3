"""The route model of a scenario: its training trips fitted by Eq. 18."""

from phev_core.scenario import load_scenario
from phev_core.trip_bag import read_trip_bag
from phev_planner.route_fitting import fit_route


def fit_scenario_route(scenario_path, segment_m=100.0, grid_m=10.0, per_trip=True):
    """``per_trip``: also each training trip's own fit (fit_route), for the plan method dp_expected."""
    scenario = load_scenario(scenario_path)
    trips = [read_trip_bag(bag) for bag in scenario.training]
    return scenario, fit_route(trips, scenario.route_id, grid_step_m=grid_m, segment_m=segment_m, per_trip=per_trip)
