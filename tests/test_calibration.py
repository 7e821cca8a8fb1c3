"""Plans calibrated in closed loop on the training trips: the landing
gain and the calibrated laws against hand calculations, the calibration carried by the
plan message and bag (and refused when malformed), and the calibration on the real
hilly_cd training trips: it picks the scale of least objective, and the law it yields
burns less fuel at x_f than the paper's law on the same plan while landing on x_f."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import BAGS
from phev_comparison.calibration import (LANDING_BAND, LANDING_PENALTY_KG_PER_SOC, CalibrationSettings, calibrate_plan,
                                      calibration_line)
from phev_comparison.library_engine import drive, vehicle_model
from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc
from phev_core.errors import InputError
from phev_core.plan import Plan, PlanCalibration, load_plan, plan_from_msg, validate_plan
from phev_core.route_model import RouteModel
from phev_core.trip_bag import read_trip_bag
from phev_ecms import ecms_core as core
from phev_ecms.equivalence import LAWS, SoCReferenceCalibratedLaw, plan_refusal
from phev_plant_sim.plant import PlantConfig

CALIBRATION = PlanCalibration(trips=3, price_scale=1.2, kp=10.0, landing_min_m=1000.0, fuel_before_kg=0.27,
                              fuel_after_kg=0.25, final_soc_before=0.299, final_soc_after=0.301)


def small_plan(calibration=CALIBRATION):
    route = RouteModel('r', np.array([0.0, 5000.0, 10000.0]), np.array([10.0, 20.0, 10.0]), np.zeros(3))
    return Plan(route_id='r', method='detailed', route=route, initial_soc=0.6, final_soc=0.3,
                soc_reference=np.array([0.6, 0.45, 0.3]), lambda0=-5.0, calibration=calibration)


def test_the_landing_gain_grows_as_length_over_the_distance_to_go():
    data = core.law_data(core.LAW_SOC_REFERENCE_CALIBRATED, kp=1.0, landing=(10000.0, 1000.0))
    # L / max(L - z, d_min) by hand: 10 km route, least distance 1 km
    for position, gain in ((0.0, 1.0), (5000.0, 2.0), (8000.0, 5.0), (9500.0, 10.0), (12000.0, 10.0)):
        assert core.landing_gain(data, position) == pytest.approx(gain)
    assert core.landing_gain(core.law_data(core.LAW_SOC_REFERENCE, kp=1.0), 9999.0) == 1.0     # no schedule


def test_the_calibrated_soc_reference_law_by_hand():
    law = SoCReferenceCalibratedLaw(small_plan(), CALIBRATION)
    # at 5 km: reference 0.45, SoC 0.44, e = 0.01, gain 2: lambda = 1.2 x -5 - 10 x 2 x 0.01 = -6.2
    assert law(100.0, 5000.0, 0.44) == pytest.approx(-6.2)
    # at 9 km: reference 0.33, SoC 0.32, gain 10: -6 - 10 x 10 x 0.01 = -7.0; no integral term
    assert law(200.0, 9000.0, 0.32) == pytest.approx(-7.0)
    assert law(300.0, 9000.0, 0.32) == pytest.approx(-7.0)        # the integral is not used


def test_the_calibrated_laws_pull_to_the_calibrations_reference_and_the_paper_law_to_the_plans():
    """A calibration carrying a reference (the plan's blended with the training trips'
    oracle trajectory): the calibrated laws pull to it, the paper's law on the same plan
    still to the plan's own; by hand at 5 km (gain 2)."""
    from phev_ecms.equivalence import LawSettings

    calibration = replace(CALIBRATION, soc_reference=(0.6, 0.5, 0.3))
    plan = small_plan(calibration)
    # reference 0.5 (not the plan's 0.45), SoC 0.44: lambda = 1.2 x -5 - 10 x 2 x 0.06 = -7.2
    assert SoCReferenceCalibratedLaw(plan, calibration)(100.0, 5000.0, 0.44) == pytest.approx(-7.2)
    paper = LAWS['soc_reference'].from_plan(plan, LawSettings(kp=10.0, ki=0.0))
    assert paper(100.0, 5000.0, 0.44) == pytest.approx(-5.0 - 10.0 * 0.01)       # Eq. 20 on the plan's 0.45
    assert calibration.reference(plan).tolist() == [0.6, 0.5, 0.3]
    assert CALIBRATION.reference(plan).tolist() == [0.6, 0.45, 0.3]            # none: the plan's own


def test_the_blended_reference_by_hand():
    """(1 - w) x the plan's reference + w x the oracle trajectory, its ends the plan's
    x0 and x_f, as float32; nothing to blend when no training trip landed, w = 0 or the plan
    is a DP's."""
    from phev_comparison.calibration import OracleTrajectory, blended_reference

    plan = small_plan(None)
    oracle_runs = OracleTrajectory(np.array([0.61, 0.55, 0.29]), (-5.2, -5.4), (True, True))
    blended = blended_reference(plan, oracle_runs, 0.5)
    assert list(blended) == pytest.approx([0.6, 0.5, 0.3])          # 0.5 x 0.45 + 0.5 x 0.55 inside
    assert [float(np.float32(x)) for x in blended] == list(blended)          # what the message carries
    assert list(blended_reference(plan, oracle_runs, 1.0)) == pytest.approx([0.6, 0.55, 0.3])
    assert blended_reference(plan, oracle_runs, 0.0) == ()
    assert blended_reference(plan, OracleTrajectory(None, (-3.0,), (False,)), 0.5) == ()
    dp = Plan(route_id='r', method='dp', route=plan.route, initial_soc=0.6, final_soc=0.3,
              soc_reference=plan.soc_reference, lambda0=-5.0)
    assert blended_reference(dp, oracle_runs, 0.5) == ()                # the DP law keeps its own trajectory


def test_the_oracle_trajectory_runs_from_x0_to_x_f_and_leaves_out_a_trip_no_price_lands():
    """hilly_cd's training trips driven at their lambda*: the mean trajectory of those that
    end within 0.005 of x_f starts at x0 and ends within 0.005 of x_f at the route's
    boundaries; expressway_ba's one training trip ends near 0.37 at the constant lambda the
    oracle settles on (no constant lambda lands it), so it gives no trajectory."""
    from phev_comparison.calibration import oracle_trajectory
    from phev_planner.scenario_route import fit_scenario_route

    model = vehicle_model()
    scenario, fit = fit_scenario_route(BAGS / 'hilly_cd' / 'scenario.yaml', per_trip=False)
    trips = [read_trip_bag(bag) for bag in scenario.training]
    oracle_runs = oracle_trajectory(model, fit.model, trips, scenario.initial_soc, scenario.final_soc)
    assert any(oracle_runs.landed) and len(oracle_runs.soc) == len(fit.model.boundaries_m), oracle_runs.landed
    assert oracle_runs.soc[0] == pytest.approx(scenario.initial_soc, abs=1e-3)
    assert abs(oracle_runs.soc[-1] - scenario.final_soc) <= LANDING_BAND
    assert all(-7.0 < lam < -4.0 for lam in oracle_runs.lambda_stars), oracle_runs.lambda_stars
    scenario, fit = fit_scenario_route(BAGS / 'expressway_ba' / 'scenario.yaml', per_trip=False)
    trips = [read_trip_bag(bag) for bag in scenario.training]
    alone = oracle_trajectory(model, fit.model, trips, scenario.initial_soc, scenario.final_soc)
    assert alone.landed == (False,) and alone.soc is None


def test_a_calibrated_law_refuses_a_plan_without_calibration():
    reason = plan_refusal(LAWS['soc_reference_calibrated'], small_plan(None))
    assert reason and 'needs a calibrated plan' in reason and 'detailed' in reason
    assert plan_refusal(LAWS['soc_reference'], small_plan(None)) is None
    assert plan_refusal(LAWS['soc_reference_calibrated'], small_plan()) is None


def test_the_calibration_travels_in_the_plan_bag_and_bad_values_are_refused(tmp_path):
    plan = small_plan()
    loaded = load_plan(plan.save(tmp_path / 'plan'))
    assert loaded.calibration == CALIBRATION
    with_reference = small_plan(replace(CALIBRATION, soc_reference=(0.6, 0.5, 0.3)))
    assert load_plan(with_reference.save(tmp_path / 'blended')).calibration.soc_reference == pytest.approx(
        (0.6, 0.5, 0.3), abs=1e-7)                                     # float32 in the message
    for bad, problem in (((0.6, 0.3), 'expected 3 values'), ((0.6, math.nan, 0.3), 'not finite'),
                         ((0.6, 1.2, 0.3), 'outside the SoC window')):
        with pytest.raises(InputError) as error:
            validate_plan(small_plan(replace(CALIBRATION, soc_reference=bad)))
        assert 'calibration_soc_reference' in str(error.value) and problem in str(error.value), str(error.value)
    assert load_plan(small_plan(None).save(tmp_path / 'plain')).calibration is None
    from phev_core.bag_types import typestore
    from phev_core.topics import PLAN

    msg = typestore().deserialize_cdr(plan.serialize(), PLAN.type)
    assert msg.calibration_trips == 3 and msg.calibration_price_scale == 1.2
    msg.calibration_price_scale = -1.0
    with pytest.raises(InputError) as error:
        plan_from_msg(msg)
    assert 'calibration_price_scale' in str(error.value) and '-1.0' in str(error.value)
    msg.calibration_price_scale, msg.calibration_landing_min_m = 1.0, math.nan
    with pytest.raises(InputError) as error:
        plan_from_msg(msg)
    assert 'calibration_landing_min_m' in str(error.value)


def test_a_plan_bag_from_before_the_calibrated_reference_is_refused_saying_what_to_do(tmp_path):
    """A plan bag written before DischargePlan gained calibration_soc_reference (its CDR is
    the message without the last field: an empty float32[] is its 4-byte length) is refused
    in one line that names the bag and says to compute the plan again."""
    from phev_core.bag_writer import BagWriter
    from phev_core.topics import PLAN

    raw = small_plan().serialize()
    assert raw[-4:] == bytes(4)                                     # the empty array's length, last
    path = tmp_path / 'old_plan'
    with BagWriter(path, {PLAN.absolute: (PLAN.type, PLAN.bag_qos())}, {}) as writer:
        writer.write(PLAN.absolute, raw[:-4], 1)
    with pytest.raises(InputError) as error:
        load_plan(path)
    text = str(error.value)
    assert str(path) in text and 'has to be computed again' in text and 'calibration_soc_reference' in text, text


def test_the_calibration_on_the_training_trips_lowers_fuel_at_x_f_and_lands():
    from phev_planner.methods import compute_plan
    from phev_planner.scenario_route import fit_scenario_route

    model = vehicle_model()
    scenario, fit = fit_scenario_route(BAGS / 'hilly_cd' / 'scenario.yaml')
    trips = [read_trip_bag(bag) for bag in scenario.training]
    plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, 'detailed')
    settings = CalibrationSettings(price_scales=(1.0, 1.1, 1.2), refine_steps=(0.05,), kp_factors=())
    calibrated, trials = calibrate_plan(model, plan, trips, scenario.initial_soc, settings)
    c = calibrated.calibration
    scales = [t.price_scale for t in trials]
    assert scales[:4] == [0.0, 1.0, 1.1, 1.2]                                     # the paper's law first
    # one coarse step beyond the grid while its best is at an edge, then the best +- 0.05
    for k in range(4, len(scales) - 2):
        best_so_far = min(trials[1:k], key=lambda t: t.objective_kg).price_scale
        assert best_so_far in (min(scales[1:k]), max(scales[1:k]))
        assert abs(abs(scales[k] - best_so_far) - 0.1) < 1e-9
    coarse = min(trials[1:-2], key=lambda t: t.objective_kg).price_scale
    assert coarse not in (min(scales[1:-2]), max(scales[1:-2])) or not 0.1 < coarse < 3.9
    assert scales[-2:] == [round(coarse - 0.05, 6), round(coarse + 0.05, 6)]
    best = min(trials[1:], key=lambda t: t.objective_kg)
    assert c.price_scale == best.price_scale and c.trips == len(trips) and plan.calibration is None
    # the figures re-derived from independent drives of the calibrated law and the formula
    config = PlantConfig(initial_soc=scenario.initial_soc)
    law = LAWS['soc_reference_calibrated'].from_plan(calibrated, None)
    results = [drive(model, trip, LAWS['soc_reference_calibrated'].from_plan(calibrated, None), config,
                     record=False).result for trip in trips]
    kg = kg_per_unit_soc(plan.lambda0)
    fuel = np.mean([fuel_at_target(r.fuel_kg, r.final_soc, scenario.final_soc, kg) for r in results])
    # the objective by hand: corrected to x_f only within the band, the penalty beyond it
    edge = [min(max(r.final_soc, scenario.final_soc - LANDING_BAND),
                scenario.final_soc + LANDING_BAND) for r in results]
    banded = np.mean([r.fuel_kg + (scenario.final_soc - x) * kg for r, x in zip(results, edge)])
    outside = np.mean([abs(r.final_soc - x) for r, x in zip(results, edge)])
    assert c.fuel_after_kg == pytest.approx(fuel, rel=1e-12)
    assert best.objective_kg == pytest.approx(banded + LANDING_PENALTY_KG_PER_SOC * outside, rel=1e-12)
    assert law.lambda0 == pytest.approx(c.price_scale * plan.lambda0)
    # what it is for: less fuel at x_f than the paper's law on the same plan, on x_f
    assert c.fuel_after_kg < 0.99 * c.fuel_before_kg, calibration_line(calibrated)
    assert all(abs(r.final_soc - scenario.final_soc) <= 0.006 for r in results), [r.final_soc for r in results]
    assert 'price scale' in calibration_line(calibrated) and 'training fuel at x_f' in calibration_line(calibrated)


def test_calibrate_rewrites_plans_of_plan_with_their_calibration(tmp_path):
    """The user's path: `plan` writes the paper's plans, `calibrate` (its executable)
    calibrates them on the scenario's training trips, prints the line and keeps the grid;
    a plan of another route is refused in one line."""
    import subprocess

    from ament_index_python.packages import get_package_prefix

    prefix = lambda package, name: str(Path(get_package_prefix(package)) / 'lib' / package / name)
    scenario = BAGS / 'hilly_cd' / 'scenario.yaml'
    done = subprocess.run([prefix('phev_planner', 'plan'), '--scenario', str(scenario), '--methods', 'detailed',
                           '--out', str(tmp_path / 'plans'), '--quiet'], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    plan_bag = next(p for p in (tmp_path / 'plans').iterdir() if p.is_dir())
    assert load_plan(plan_bag).calibration is None
    config = tmp_path / 'calibration.yaml'
    config.write_text('calibration:\n  kp: 5.0\n  landing_min_m: 1000.0\n  price_scales: [1.0, 1.15]\n'
                      '  refine_steps: []\n')
    done = subprocess.run([prefix('phev_bringup', 'calibrate'), '--scenario', str(scenario), '--config', str(config),
                           str(plan_bag)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    calibration = load_plan(plan_bag).calibration
    assert calibration is not None and calibration.trips == 3
    assert 'calibrated detailed on 3 training trips: price scale' in done.stdout
    # the paper's law, the grid, then (a grid of two always has its best at an edge) a step
    # of 0.15 outward at a time while the best is the outermost: the kept scale is the least objective
    # (rows at a stiffer kp come after, if the best at kp 5 leaves a training trip outside the band)
    rows = [line.split(',') for line in
            (plan_bag.parent / f'{plan_bag.name}_calibration.csv').read_text().splitlines()[1:]]
    at_kp = [row for row in rows[1:] if float(row[4]) == 5.0]
    scales = [float(row[0]) for row in rows[:1] + at_kp]
    assert scales[:3] == [0.0, 1.0, 1.15] and len(scales) >= 4 and scales[3] in (0.85, 1.3)
    assert float(rows[0][4]) == 600.0 and all(float(row[4]) in (5.0, 10.0, 20.0) for row in rows[1:])
    best_at_kp = min(at_kp, key=lambda row: float(row[2]))
    assert float(best_at_kp[0]) not in (min(scales[1:]), max(scales[1:]))     # the search stopped past its best
    best = min(rows[1:], key=lambda row: float(row[2]))
    assert calibration.price_scale == pytest.approx(float(best[0])) and calibration.kp == float(best[4])
    other = subprocess.run([prefix('phev_bringup', 'calibrate'), '--scenario', str(BAGS / 'hilly_dc' / 'scenario.yaml'),
                            str(plan_bag)], capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "route_id = 'hilly_cd': the scenario is of route 'hilly_dc'" in other.stderr
    assert 'Traceback' not in other.stderr


@pytest.mark.parametrize('optimum, expected, extension', [
    (1.03, 1.05, []),                       # inside the grid: grid and refinement only
    (2.0, 2.0, [1.6, 1.8, 2.0, 2.2]),      # beyond its top: one coarse step at a time, then refined
    (0.13, 0.15, [0.4, 0.2]),              # below its bottom, never to 0
])
def test_the_scale_search_goes_past_the_grid_when_its_best_is_at_an_edge(optimum, expected, extension):
    """search_scales on a hand-made objective (fuel rising as |scale - optimum|, its minimum
    known): the coarse grid 0.6..1.4, steps of 0.2 outward while the best is the edge, then
    +- 0.1 and +- 0.05 around the best."""
    from phev_comparison.calibration import TrialScore, search_scales

    tried = []

    def trial(scale):
        if scale <= 0 or any(abs(t.price_scale - scale) < 1e-9 for t in tried):
            return
        tried.append(TrialScore(scale, abs(scale - optimum), abs(scale - optimum), ()))

    search_scales(trial, lambda: tried, CalibrationSettings())
    scales = [t.price_scale for t in tried]
    assert scales[:5] == [0.6, 0.8, 1.0, 1.2, 1.4]
    assert scales[5:5 + len(extension)] == pytest.approx(extension)
    assert len(scales) == 5 + len(extension) + 4                      # two refine steps, two scales each
    assert min(tried, key=lambda t: t.objective_kg).price_scale == pytest.approx(expected)


def test_the_gain_is_raised_while_the_best_scale_leaves_a_training_trip_outside_the_band():
    """search_gains on a hand-made objective: at kp 10 every scale ends 0.004 outside the
    band, at kp 20 none does and the best scale is 0.1 higher; the search tries kp 20 around
    the best scale at kp 10 (+- 0.2: twice the largest refine step), refines it, and does not
    go on to kp 40 once a pair lands."""
    from phev_comparison.calibration import TrialScore, search_gains

    def search(lands_from_kp):
        tried = []

        def trial(scale, kp):
            if scale <= 0 or any(abs(t.price_scale - scale) < 1e-9 and t.kp == kp for t in tried):
                return
            outside = 0.004 if kp < lands_from_kp else 0.0
            fuel = 0.1 + abs(scale - (1.2 if kp < 20.0 else 1.3))
            tried.append(TrialScore(scale, fuel, fuel + LANDING_PENALTY_KG_PER_SOC * outside, (), kp, outside))

        search_gains(trial, lambda: tried, CalibrationSettings())
        return tried

    tried = search(lands_from_kp=20.0)
    assert {t.kp for t in tried} == {10.0, 20.0}
    stiffer = [t.price_scale for t in tried if t.kp == 20.0]
    assert stiffer[:3] == pytest.approx([1.0, 1.2, 1.4])               # around 1.2, the best at kp 10
    best = min(tried, key=lambda t: t.objective_kg)
    assert best.kp == 20.0 and best.price_scale == pytest.approx(1.3)
    # a plan that lands at kp 10 keeps it: nothing is tried at a stiffer gain
    assert {t.kp for t in search(lands_from_kp=0.0)} == {10.0}


def test_a_plan_whose_pull_cannot_land_it_is_calibrated_with_a_stiffer_one():
    """The user's case (a fleet commuter's plan that no price scale lands): hilly_cd's
    detailed plan with a pull of kp 0.5, too weak to land its training trips at any scale of
    the grid, is searched again at kp 2 (factor 4) and kept there; the calibrated law, driven
    again, lands every training trip within x_f +- 0.005."""
    from phev_planner.methods import compute_plan
    from phev_planner.scenario_route import fit_scenario_route

    model = vehicle_model()
    scenario, fit = fit_scenario_route(BAGS / 'hilly_cd' / 'scenario.yaml')
    trips = [read_trip_bag(bag) for bag in scenario.training]
    plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, 'detailed')
    settings = CalibrationSettings(kp=0.5, price_scales=(1.0, 1.1, 1.2), refine_steps=(0.05,), kp_factors=(4.0,),
                                   reference_blend=0.0)          # the plan's own reference
    calibrated, trials = calibrate_plan(model, plan, trips, scenario.initial_soc, settings)
    weak = [t for t in trials[1:] if t.kp == 0.5]
    assert weak and all(any(abs(x - scenario.final_soc) > LANDING_BAND for x in t.final_socs) for t in weak)
    assert calibrated.calibration.kp == 2.0
    config = PlantConfig(initial_soc=scenario.initial_soc)
    finals = [drive(model, trip, LAWS['soc_reference_calibrated'].from_plan(calibrated, None), config,
                    record=False).result.final_soc for trip in trips]
    assert all(abs(x - scenario.final_soc) <= LANDING_BAND for x in finals), finals


def test_the_calibrated_laws_pull_compares_energy_states():
    """With the ECMS's vehicle tables the landing pull adds to SoC what the car's speed
    returns at a stop and to the reference what the route model's speed there returns,
    less what its end speed returns (ecms_core.energy_state_offset); by hand from
    stop_recovery_soc on small_plan's route (10, 20, 10 m/s at 0, 5, 10 km)."""
    from phev_ecms.ecms import ECMS

    model = vehicle_model()
    data = ECMS(model).data
    per_radian = model.vehicle.wheel_radius / model.vehicle.final_drive_ratio
    back_10, back_20 = model.stop_recovery_soc([10.0, 20.0])
    law = SoCReferenceCalibratedLaw(small_plan(), CALIBRATION)
    # at 5 km at the route's speed, 20 m/s: e = 0.45 + back_20 - back_10 - back_20 - 0.44, gain 2
    expected = 1.2 * -5.0 - 10.0 * 2.0 * (0.45 - back_10 - 0.44)
    assert law(100.0, 5000.0, 0.44, motor_speed=20.0 / per_radian, ecms_data=data) == pytest.approx(expected)
    # at rest on the route's end, on x_f: no pull (the plan's car lands at 10 m/s, the trip at rest)
    assert law(200.0, 10000.0, 0.30, motor_speed=0.0, ecms_data=data) == pytest.approx(-6.0)
    # still at 10 m/s there: what the stop will return counts as surplus already, gain 10
    assert law(300.0, 10000.0, 0.30, motor_speed=10.0 / per_radian, ecms_data=data) == pytest.approx(
        -6.0 + 10.0 * 10.0 * back_10)
    assert back_10 > 0.001                                          # a pull worth testing
    # without the vehicle's tables: the SoC alone (as the paper's laws always are)
    assert law(400.0, 5000.0, 0.44) == pytest.approx(-6.2)


def test_an_ecms_variant_is_calibrated_with_its_own_gain_and_a_bad_one_is_named(tmp_path):
    """config/calibration.yaml's controllers give an ECMS variant (strategies.CONTROLLERS)
    its own kp and reference_blend; the others keep the general ones. A value that is no
    number, out of range, or a field a variant cannot set is refused in one line naming the
    file."""
    config = tmp_path / 'calibration.yaml'
    config.write_text('calibration:\n  kp: 10.0\n  reference_blend: 0.75\n  controllers:\n'
                      '    preview: {kp: 5.0, reference_blend: 0.5}\n')
    settings = CalibrationSettings.from_config(config)
    assert (settings.for_controller('preview').kp, settings.for_controller('preview').reference_blend) == (5.0, 0.5)
    assert (settings.for_controller('').kp, settings.for_controller('').reference_blend) == (10.0, 0.75)
    assert settings.for_controller('preview').landing_min_m == settings.landing_min_m
    for bad in ('{preview: {kp: -1.0}}', '{preview: {kp: fast}}', '[5.0]', '{preview: {reference_blend: 2}}',
                '{preview: {landing_min_m: 10}}', '{preview: 5.0}'):
        config.write_text(f'calibration:\n  kp: 10.0\n  controllers: {bad}\n')
        with pytest.raises(InputError, match=str(config)):
            CalibrationSettings.from_config(config)
