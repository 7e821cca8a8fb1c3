"""Where on the route the ECMS reads its plan: the GPS fix matched to the plan's geometry
(ecms_core.route_position), on a hand-drawn route and on the shipped trips that start
away from their route (expressway_ba trip_065) or leave it for a detour (hilly_dc trip_101)."""

import math

import numpy as np
import pytest

from conftest import BAGS
from phev_core.plan import Plan, plan_from_msg
from phev_core.route_model import RouteModel
from phev_core.trip import haversine_m
from phev_core.trip_bag import read_trip_bag
from phev_ecms.equivalence import SoCReferenceLaw
from phev_planner.route_fitting import fit_route

LAT0, LON0 = 57.0, 12.0
M_PER_DEG = 6371000.0 * math.pi / 180.0          # the sphere of phev_core.trip.haversine_m


def east_then_north(east_m, north_m):
    """A fix east_m east and north_m north of (LAT0, LON0), on the sphere's local frame."""
    return LAT0 + north_m / M_PER_DEG, LON0 + east_m / (M_PER_DEG * math.cos(math.radians(LAT0)))


def l_shaped_plan():
    """10 km: 5 km east from (LAT0, LON0), then 5 km north; boundaries every 500 m."""
    boundaries = np.arange(0.0, 10001.0, 500.0)
    fixes = [east_then_north(min(s, 5000.0), max(s - 5000.0, 0.0)) for s in boundaries]
    route = RouteModel('l_shape', boundaries, np.full(boundaries.size, 15.0), np.zeros(boundaries.size),
                       boundary_latitude=np.array([f[0] for f in fixes]),
                       boundary_longitude=np.array([f[1] for f in fixes]))
    return Plan('l_shape', 'detailed', route, 0.5, 0.3, soc_reference=np.linspace(0.5, 0.3, boundaries.size),
                lambda0=-5.0)


def position_of(law, odometer, fix):
    law(0.0, odometer, 0.4, *fix)
    return law.route_position


def test_a_fix_beside_the_route_projects_onto_it():
    law = SoCReferenceLaw(l_shaped_plan(), kp=0.0, ki=0.0)
    # 30 m north of the east leg at 2.5 km (a parallel lane, GPS error): 2500 m along
    assert position_of(law, 2520.0, east_then_north(2500.0, 30.0)) == pytest.approx(2500.0, abs=1.0)
    # then 1 km up the north leg: 5000 + 1000
    assert position_of(law, 6100.0, east_then_north(5000.0 + 20.0, 1000.0)) == pytest.approx(6000.0, abs=1.0)


def test_before_the_route_and_on_a_detour_the_position_waits_and_without_a_fix_it_dead_reckons():
    law = SoCReferenceLaw(l_shaped_plan(), kp=0.0, ki=0.0)
    # the trip starts 300 m south of the route's start: not on it yet, position 0
    assert position_of(law, 0.0, east_then_north(0.0, -300.0)) == 0.0
    assert position_of(law, 280.0, east_then_north(0.0, -20.0 - 0.0)) == pytest.approx(0.0, abs=1.0)
    assert position_of(law, 1300.0, east_then_north(1000.0, 0.0)) == pytest.approx(1000.0, abs=1.0)
    # a detour 400 m north of the east leg: held at the last match, whatever the odometer says
    assert position_of(law, 3000.0, east_then_north(2700.0, 0.0)) == pytest.approx(2700.0, abs=1.0)
    for odometer, east in ((3500.0, 2900.0), (5000.0, 3500.0), (6500.0, 4200.0)):
        assert position_of(law, odometer, east_then_north(east, 400.0)) == pytest.approx(2700.0, abs=1.0)
    # back on the route at the corner: 5000, though the odometer ran 4500 m since the last match
    assert position_of(law, 7500.0, east_then_north(5000.0, 0.0)) == pytest.approx(5000.0, abs=1.0)
    # no fix (NaN) for 800 m of odometer: dead reckoning from the last match
    assert position_of(law, 8300.0, (math.nan, math.nan)) == pytest.approx(5800.0, abs=1.0)
    # an impossible fix is no fix either
    assert position_of(law, 8400.0, (123.0, 12.0)) == pytest.approx(5900.0, abs=1.0)


def test_a_route_that_comes_back_along_itself_is_followed_by_continuity():
    """Out and back on one road: every fix of the way back lies on the way out too; the
    match near the last one decides."""
    boundaries = np.arange(0.0, 4001.0, 250.0)
    fixes = [east_then_north(s if s <= 2000.0 else 4000.0 - s, 0.0) for s in boundaries]
    route = RouteModel('out_and_back', boundaries, np.full(boundaries.size, 15.0), np.zeros(boundaries.size),
                       boundary_latitude=np.array([f[0] for f in fixes]),
                       boundary_longitude=np.array([f[1] for f in fixes]))
    law = SoCReferenceLaw(Plan('out_and_back', 'detailed', route, 0.5, 0.3,
                               soc_reference=np.full(boundaries.size, 0.4), lambda0=-5.0), kp=0.0, ki=0.0)
    for odometer in np.arange(0.0, 4001.0, 10.0):
        east = odometer if odometer <= 2000.0 else 4000.0 - odometer
        assert position_of(law, odometer, east_then_north(east, 5.0)) == pytest.approx(odometer, abs=2.0)


def test_a_trip_that_leaves_out_a_loop_of_its_route_picks_it_up_after_the_loop():
    """The route drives 1 km east and back before it heads north; this trip heads north at
    once. Its odometer trails the route position by the 2 km loop, so the search near the
    last match cannot find it: after 500 m off the route it searches the rest of the route."""
    boundaries = np.arange(0.0, 6001.0, 250.0)
    def on_route(s):
        if s <= 1000.0:
            return east_then_north(s, 0.0)
        if s <= 2000.0:
            return east_then_north(2000.0 - s, 0.0)
        return east_then_north(0.0, s - 2000.0)
    fixes = [on_route(s) for s in boundaries]
    route = RouteModel('loop_first', boundaries, np.full(boundaries.size, 15.0), np.zeros(boundaries.size),
                       boundary_latitude=np.array([f[0] for f in fixes]),
                       boundary_longitude=np.array([f[1] for f in fixes]))
    law = SoCReferenceLaw(Plan('loop_first', 'detailed', route, 0.5, 0.3, soc_reference=np.full(boundaries.size, 0.4),
                               lambda0=-5.0), kp=0.0, ki=0.0)
    positions = [position_of(law, odometer, east_then_north(0.0, odometer)) for odometer in np.arange(0.0, 3001.0, 0.5)]
    assert positions[0] == pytest.approx(0.0, abs=1.0)
    assert max(positions[:400]) < 60.0                  # the first 200 m: near the start, not yet found
    assert positions[-1] == pytest.approx(2000.0 + 3000.0, abs=2.0)
    assert np.all(np.diff(positions) >= 0.0)            # never back


def test_without_geometry_the_odometer_is_the_route_position():
    plan = l_shaped_plan()
    bare = RouteModel('l_shape', plan.route.boundaries_m, plan.route.boundary_speed, plan.route.boundary_altitude)
    law = SoCReferenceLaw(Plan('l_shape', 'detailed', bare, 0.5, 0.3, soc_reference=plan.soc_reference,
                               lambda0=-5.0), kp=0.0, ki=0.0)
    assert position_of(law, 1234.0, east_then_north(9000.0, 9000.0)) == 1234.0


def test_plan_messages_carry_the_geometry_and_refuse_a_half_one():
    from rclpy.serialization import serialize_message

    from phev_core.bag_types import typestore
    from phev_msgs.msg import DischargePlan

    plan = l_shaped_plan()
    msg = DischargePlan(**{name: value for name, value in plan.fields().items()})
    back = plan_from_msg(msg)
    assert back.route.has_geometry
    np.testing.assert_array_equal(back.route.boundary_latitude, plan.route.boundary_latitude)
    np.testing.assert_array_equal(back.route.boundary_longitude, plan.route.boundary_longitude)
    msg.boundary_lat_lon_deg = msg.boundary_lat_lon_deg[:-1]
    with pytest.raises(Exception, match=r"boundary_lat_lon_deg.*expected 2 x geometry_points = 42 values"):
        plan_from_msg(msg)
    msg.geometry_points, msg.boundary_lat_lon_deg = 20, msg.boundary_lat_lon_deg[:-1]
    with pytest.raises(Exception, match=r"geometry_points.*expected 21, one GPS position per segment boundary"):
        plan_from_msg(msg)
    msg.geometry_points, msg.boundary_lat_lon_deg = 0, []
    assert not plan_from_msg(msg).route.has_geometry          # none at all: the odometer
    # with and without geometry, rosbags reads what rclpy wrote (no bytes left over)
    for points in (0, 21):
        msg = DischargePlan(**{name: value for name, value in plan.fields().items()})
        if not points:
            msg.geometry_points, msg.boundary_lat_lon_deg = 0, []
        decoded = typestore().deserialize_cdr(serialize_message(msg), 'phev_msgs/msg/DischargePlan')
        assert decoded.geometry_points == points and len(decoded.boundary_lat_lon_deg) == 2 * points


def route_positions_along(law, trip, step_m=5.0):
    odometer = np.arange(0.0, trip.length_m, step_m)
    latitude = np.interp(odometer, trip.distance_m, trip.latitude_deg)
    longitude = np.interp(odometer, trip.distance_m, trip.longitude_deg)
    return odometer, np.array([position_of(law, *point) for point in zip(odometer, zip(latitude, longitude))])


def law_on_route_of(route, training):
    model = fit_route(training, route).model
    assert model.has_geometry
    return SoCReferenceLaw(Plan(route, 'detailed', model, 0.5, 0.3, soc_reference=np.full(model.segments + 1, 0.4),
                                lambda0=-5.0), kp=0.0, ki=0.0), model


def test_a_trip_that_starts_two_km_before_its_route_finds_the_route_by_gps():
    """expressway_ba's route is its one training trip (trip_030, 23.2 km); trip_065 (25.1 km)
    starts about 2 km before it. By GPS the car is at the route's start until it joins it,
    then its route position trails the odometer by that lead, and it ends where trip_030 ended."""
    trip_030, trip_065 = (read_trip_bag(BAGS / 'expressway_ba' / name) for name in ('trip_030', 'trip_065'))
    law, route = law_on_route_of('expressway_ba', [trip_030])
    odometer, position = route_positions_along(law, trip_065)
    lead = trip_065.length_m - trip_030.length_m
    assert 1800.0 < lead < 2100.0
    # the last fixes of the two trips, by the haversine: how far apart the trips ended
    ends_apart = haversine_m(trip_030.latitude_deg[-1], trip_030.longitude_deg[-1], trip_065.latitude_deg[-1],
                             trip_065.longitude_deg[-1])
    assert abs(position[-1] - route.boundaries_m[-1]) < ends_apart + 150.0
    # mid-trip: the odometer leads the route position by the extra start (the trips' lengths
    # differ by a little more than the start: within 200 m), and both advance together
    middle = (odometer > 5000.0) & (odometer < 20000.0)
    offset = odometer[middle] - position[middle]
    assert abs(np.mean(offset) - lead) < 200.0
    assert np.ptp(offset) < 50.0
    first_km = odometer < 1000.0
    assert np.all(position[first_km] < 100.0)


def test_a_detour_holds_the_route_position_until_the_car_is_back():
    """hilly_dc trip_101 leaves its route at about 8.2 km for a detour of about 4.4 km; the
    route position must not run on with the odometer there."""
    scenario_trips = [read_trip_bag(BAGS / 'hilly_dc' / name) for name in ('trip_025', 'trip_099')]
    trip_101 = read_trip_bag(BAGS / 'hilly_dc' / 'trip_101')
    law, route = law_on_route_of('hilly_dc', scenario_trips)
    odometer, position = route_positions_along(law, trip_101)
    detour = (odometer > 9500.0) & (odometer < 11500.0)
    # the detour's roads pass within 100 m of the route here and there: the position may
    # creep along the route a little, never with the odometer's 2 km
    assert 7500.0 < position[detour].min() and position[detour].max() < 8700.0
    assert position[-1] > route.boundaries_m[-1] - 500.0            # it ends at the route's end ...
    assert trip_101.length_m > route.boundaries_m[-1] + 4000.0      # ... though its odometer runs 4 km past it


def test_the_plant_publishes_the_replayed_trips_gps_fix_at_the_cars_position():
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import Plant, PlantConfig
    from phev_plant_sim.rule_controller import RuleController

    trip = read_trip_bag(BAGS / 'expressway_ba' / 'trip_065')
    vehicle = load_vehicle(default_vehicle_path())
    plant, controller = Plant(vehicle, trip, PlantConfig(initial_soc=0.55)), RuleController(vehicle)
    checked = 0
    while not plant.finished and plant.k < 60000:
        state = plant.observe()
        if plant.k % 5000 == 0:
            # the logged track, linear in the logged distance, at the car's own odometer
            latitude = np.interp(state.position_m, trip.distance_m, trip.latitude_deg)
            longitude = np.interp(state.position_m, trip.distance_m, trip.longitude_deg)
            assert haversine_m(state.latitude_deg, state.longitude_deg, latitude, longitude) < 5.0
            checked += 1
        plant.step(controller(state))
    assert checked == 12 and state.position_m > 7000.0
