"""Closed-loop calibration of a plan on the training trips: the price of
charge a plan hands the ECMS, tuned so that the ECMS following it in the plant burns the
least fuel at x_f on the trips the route model was fitted to.

Why: a plan prices charge on the planning model, which books net charge close to, but
not as, the plant does (phev_plant_sim.model_check); the paper's laws (Eqs.
20-22) then follow the plan's SoC shape with stiff feedback, so a plan that prices
charge a few per cent too cheaply spends it early and the feedback runs the engine late.
The calibrated laws (phev_ecms.equivalence ``*_calibrated``) take the plan's price
times a scale and pull to the plan's trajectory with a gain that grows as the remaining
distance shrinks (ecms_core.landing_gain): the price decides mid-route, the pull lands
the trip on x_f.

The calibration chooses the scale from a coarse grid (extended while its best is at an edge) refined around
its best (search_scales), each candidate driven on every training
trip through the closed loop the runs use (phev_comparison.library_engine.drive); the gain
and its least distance are the project's (config/calibration.yaml, tuned on the shipped
routes' training trips with tools/tune_landing.py). A plan whose best scale still leaves
a training trip outside x_f +- 0.005 is searched again with the gain times each of
``kp_factors`` in turn, around that best scale, until one lands (search_gains): no scale
lands a plan whose price is far off (a fleet commuter's detailed plan priced charge at
-1.10 EUR per unit SoC and ended its training trips 0.284-0.294 at every scale tried),
and one gain tuned over the shipped routes does not suit it.

The reference the calibrated SoC-reference law pulls to is the plan's own blended with the training
trips' oracle trajectory (oracle_trajectory: each training trip driven at the
constant lambda that lands it on x_f, chosen in hindsight, its SoC taken at the share of
the trip the route's boundaries mark, averaged over the trips whose run ends within
x_f +- 0.005): x_cal = (1 - w) x_plan + w x_oracle, w = ``reference_blend``. Why: the
plans take their SoC shape from the planning model on the mean route, and that shape, not
the price, decides the calibrated laws' fuel; on the synthetic commute
the calibrated detailed law spent on the motorway charge that the constant-lambda oracle
keeps for the city (docs/architecture.md, "Calibrated plans"). The paper's laws keep the plan's own reference, and so
does the
calibrated DP law (blended_reference says why). Objective, the honest one: the mean
fuel at x_f (charge-corrected at the plan's lambda0, within x_f +- 0.005 only) plus
LANDING_PENALTY_KG_PER_SOC for every unit of SoC a trip ends outside that band; nothing
rewards tracking. The paper's
law on the same plan is driven on the same trips for the "before" figures. Validation
trips are never used.
"""

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from phev_core.charge_balance import SOC_TARGET_TOLERANCE, fuel_at_target, kg_per_unit_soc
from phev_core.plan import PLAN_METHODS, PlanCalibration
from phev_core.processes import worker_threads

# the law the paper gives each plan method, and the calibrated law that replaces it
PAPER_LAW = {'detailed': 'soc_reference', 'simplified': 'soc_reference', 'dp': 'cost_to_go',
             'dp_expected': 'cost_to_go'}
CALIBRATED_LAW = {'detailed': 'soc_reference_calibrated', 'simplified': 'soc_reference_calibrated',
                  'dp': 'cost_to_go_calibrated', 'dp_expected': 'cost_to_go_calibrated'}
LANDING_PENALTY_KG_PER_SOC = 5.0      # 0.05 kg for a trip 0.01 outside the band: far more than any saving
LANDING_BAND = SOC_TARGET_TOLERANCE   # 0.005


@dataclass(frozen=True)
class CalibrationSettings:
    """The calibrated laws' gain (EUR per unit SoC per unit SoC error at the route's
    start), the landing gain's least remaining distance, and the price scales tried."""

    kp: float = 10.0
    landing_min_m: float = 1000.0
    price_scales: tuple = (0.6, 0.8, 1.0, 1.2, 1.4)     # the coarse grid
    refine_steps: tuple = (0.1, 0.05)                     # then the best +- each step in turn
    kp_factors: tuple = (2.0, 4.0)                        # while the best leaves a trip outside the band
    reference_blend: float = 0.75                         # w: the oracle trajectory's share of the reference
    # (ECMS variant, ((field, value), ...)): a variant's own kp and reference_blend, where not the above
    controllers: tuple = ()

    def for_controller(self, controller=''):
        """The settings a plan is calibrated with for the ECMS variant ``controller``
        (phev_comparison.strategies.CONTROLLERS): its own kp and reference_blend where it has them."""
        return replace(self, **dict(dict(self.controllers).get(controller, ())))

    @classmethod
    def from_config(cls, path=None):
        """config/calibration.yaml of phev_comparison (or ``path``)."""
        from phev_core.errors import InputError, load_yaml_mapping

        if path is None:
            from ament_index_python.packages import get_package_share_directory

            path = Path(get_package_share_directory('phev_comparison')) / 'config' / 'calibration.yaml'
        values = load_yaml_mapping(path, 'calibration settings').get('calibration', {})
        if not isinstance(values, dict):
            raise InputError(path, 'calibration', values, 'expected a mapping of calibration settings')
        try:
            settings = cls(kp=float(values.get('kp', cls.kp)),
                           landing_min_m=float(values.get('landing_min_m', cls.landing_min_m)),
                           price_scales=tuple(float(x) for x in values.get('price_scales', cls.price_scales)),
                           refine_steps=tuple(float(x) for x in values.get('refine_steps', cls.refine_steps)),
                           kp_factors=tuple(float(x) for x in values.get('kp_factors', cls.kp_factors)),
                           reference_blend=float(values.get('reference_blend', cls.reference_blend)),
                           controllers=tuple(sorted(
                               (str(name), tuple(sorted((str(field), float(value)) for field, value in own.items())))
                               for name, own in (values.get('controllers') or {}).items())))
        except (TypeError, ValueError, AttributeError) as error:
            raise InputError(path, 'calibration', values, f"expected numbers ({error})") from None
        own = [dict(fields) for _, fields in settings.controllers]
        if any(set(fields) - {'kp', 'reference_blend'} for fields in own):
            raise InputError(path, 'calibration.controllers', values.get('controllers'),
                             'a variant sets only kp and reference_blend')
        if any(not fields.get('kp', 0.0) >= 0 or not 0.0 <= fields.get('reference_blend', 0.0) <= 1.0
               for fields in own):
            raise InputError(path, 'calibration.controllers', values.get('controllers'),
                             'expected kp >= 0 and reference_blend in [0, 1]')
        if settings.kp < 0 or settings.landing_min_m <= 0 or not settings.price_scales or \
                min(settings.price_scales) <= 0 or any(not factor > 1.0 for factor in settings.kp_factors):
            raise InputError(path, 'calibration', values,
                             'expected kp >= 0, landing_min_m > 0, price_scales > 0, kp_factors > 1')
        if not 0.0 <= settings.reference_blend <= 1.0:
            raise InputError(path, 'calibration.reference_blend', settings.reference_blend,
                             'expected a share in [0, 1]')
        return settings


@dataclass(frozen=True)
class TrialScore:
    """One candidate on the training trips: mean fuel at x_f, the objective, final SoCs."""

    price_scale: float
    fuel_at_target_kg: float
    objective_kg: float
    final_socs: tuple
    kp: float = 0.0
    outside_soc: float = 0.0        # mean SoC beyond x_f +- LANDING_BAND over the trips


def score_runs(results, final_soc, kg_per_soc, price_scale=1.0, kp=0.0):
    """The calibration's objective over some trips. Fuel at x_f, with the charge correction
    taken only within the landing band: a trip ending outside it is corrected to the
    band's edge and pays LANDING_PENALTY_KG_PER_SOC per unit SoC beyond, so a plan that
    prices charge dearly cannot buy a better score by ending high (its surplus credited at
    its own dear lambda0). ``fuel_at_target_kg`` is the plain charge-corrected mean."""
    fuel = [fuel_at_target(r.fuel_kg, r.final_soc, final_soc, kg_per_soc) for r in results]
    edge = [min(max(r.final_soc, final_soc - LANDING_BAND), final_soc + LANDING_BAND) for r in results]
    banded = [fuel_at_target(r.fuel_kg, x, final_soc, kg_per_soc) for r, x in zip(results, edge)]
    outside = [abs(r.final_soc - x) for r, x in zip(results, edge)]
    return TrialScore(price_scale, float(np.mean(fuel)),
                      float(np.mean(banded) + LANDING_PENALTY_KG_PER_SOC * np.mean(outside)),
                      tuple(round(float(r.final_soc), 4) for r in results), kp, float(np.mean(outside)))


MAX_PRICE_SCALE = 4.0


def search_scales(trial, tried, settings):
    """The price scales to try, in order: the coarse grid; while its best is the grid's
    largest or smallest scale, one coarse step further out (a plan that prices charge far
    off its commuter's trips has its best beyond the grid: on one fleet commuter the best of
    the grid was its edge, and the refinement stopped 0.15 beyond it), within
    (0, MAX_PRICE_SCALE]; then the best +- each refine step. ``trial(scale)`` scores a scale
    (once), ``tried()`` gives every TrialScore so far."""
    for scale in settings.price_scales:
        trial(scale)
    grid = sorted(settings.price_scales)
    coarse = min(np.diff(grid)) if len(grid) > 1 else 0.2
    while True:
        best = min(tried(), key=lambda t: t.objective_kg).price_scale
        scales = [t.price_scale for t in tried()]
        if best >= max(scales) - 1e-9 and best + coarse <= MAX_PRICE_SCALE + 1e-9:
            trial(round(best + coarse, 6))
        elif best <= min(scales) + 1e-9 and best - coarse > 1e-9:
            trial(round(best - coarse, 6))
        else:
            break
    for step in settings.refine_steps:
        centre = min(tried(), key=lambda t: t.objective_kg).price_scale
        trial(round(centre - step, 6))
        trial(round(centre + step, 6))


def search_gains(trial, tried, settings):
    """The (price scale, kp) pairs to try: search_scales at ``settings.kp``; then, while the
    best so far leaves a training trip outside the band (outside_soc > 0), search_scales
    again at kp times the next of ``kp_factors``, its coarse grid the best scale so far
    +- its refine steps' largest, twice (a stiffer pull moves the best scale less than
    the grid's width). ``trial(scale, kp)`` scores a pair (once), ``tried()`` gives every
    TrialScore so far."""
    search_scales(lambda scale: trial(scale, settings.kp),
                  lambda: [t for t in tried() if t.kp == settings.kp], settings)
    step = 2 * max(settings.refine_steps, default=0.1)
    for factor in settings.kp_factors:
        best = min(tried(), key=lambda t: t.objective_kg)
        if best.outside_soc <= 0.0:
            break
        kp = settings.kp * factor
        around = tuple(round(best.price_scale + k * step, 6) for k in (-1, 0, 1) if best.price_scale + k * step > 1e-9)
        search_scales(lambda scale: trial(scale, kp), lambda: [t for t in tried() if t.kp == kp],
                      replace(settings, price_scales=around))


@dataclass(frozen=True)
class OracleTrajectory:
    """The training trips' oracle trajectory at a route's boundaries (None: no trip's
    run landed), and each trip's lambda* and whether its run landed."""

    soc: object
    lambda_stars: tuple
    landed: tuple


def oracle_trajectory(model, route, trips, initial_soc, final_soc, jobs=2, decision_period_s=2.0, preview=None):
    """Each trip driven at its constant-lambda oracle's lambda* (phev_ecms.oracle: the one
    price that lands it on x_f, chosen in hindsight), its SoC taken where the trip has driven
    the share z / L of its distance that each of ``route``'s boundaries marks; the mean over
    the trips whose run ends within LANDING_BAND of x_f (the oracle aims at 0.002 but the
    final SoC jumps with lambda on some trips: hilly_cd's end 0.305-0.307; a trip no
    constant lambda brings near x_f says nothing about where charge is best spent).
    ``decision_period_s`` and ``preview``: the ECMS that drives them (library_engine.drive's)."""
    from phev_ecms.oracle import ConstantLambdaLaw, constant_lambda_oracle
    from phev_plant_sim import plant_core
    from phev_plant_sim.plant import PlantConfig
    from phev_comparison.library_engine import drive

    config = PlantConfig(initial_soc=initial_soc)
    position, soc = (list(plant_core.SNAPSHOT_SLOTS).index(name) for name in ('position_m', 'soc'))
    share = np.asarray(route.boundaries_m, float) / float(route.boundaries_m[-1])

    def one(trip):
        oracle = constant_lambda_oracle(lambda law: drive(model, trip, law, config, decision_period_s,
                                                          record=False, preview=preview).result, final_soc)
        run = drive(model, trip, ConstantLambdaLaw(oracle.lambda_star), config, decision_period_s, preview=preview)
        driven = run.record[:, position]
        landed = abs(run.result.final_soc - final_soc) <= LANDING_BAND and driven[-1] > 0.0
        curve = np.interp(share, driven / max(driven[-1], 1e-9), run.record[:, soc]) if landed else None
        return oracle.lambda_star, landed, curve

    with worker_threads(jobs) as pool:
        runs = list(pool.map(one, trips))
    curves = [curve for _, landed, curve in runs if landed]
    return OracleTrajectory(np.mean(curves, axis=0) if curves else None,
                              tuple(float(lam) for lam, _, _ in runs), tuple(bool(landed) for _, landed, _ in runs))


def uses_oracle_trajectory(method, blend):
    """Whether a plan of ``method`` is calibrated with the training trips' oracle trajectory
    at ``blend`` (settings.reference_blend): a SoC-reference plan at blend > 0
    (blended_reference says why not a DP plan)."""
    return blend > 0.0 and not PLAN_METHODS[method].cost_to_go


def blended_reference(plan, oracle_runs, blend):
    """(1 - blend) x the plan's SoC reference + blend x the oracle trajectory, its ends
    the plan's (x0 and x_f), as float32 values (what the plan message carries); () when
    there is nothing to blend, and for a cost-to-go plan: the DP law prices charge by
    dJ/dx(z, x), which already says where charge is worth more, and its pull to the DP's own
    trajectory agrees with that price; pulled to the blend instead, the DP laws burned more
    held out (fuel at x_f against CDCS, mean of 13 folds: DP -6.60 -> -6.45 %, DP over the
    demands -6.63 -> -6.43 %), the SoC-reference laws less (detailed -6.55 -> -6.68 %,
    simplified -6.41 -> -7.03 %; docs/tuning/tune_landing_heldout_2026-12-21_blend.txt)."""
    if oracle_runs is None or oracle_runs.soc is None or not uses_oracle_trajectory(plan.method, blend):
        return ()
    own = np.asarray(plan.soc_reference, float)
    mixed = (1.0 - blend) * own + blend * np.asarray(oracle_runs.soc, float)
    mixed[0], mixed[-1] = own[0], own[-1]
    return tuple(float(x) for x in mixed.astype(np.float32))


def calibrate_plan(model, plan, trips, initial_soc, settings=CalibrationSettings(), paper_settings=None,
                   jobs=2, decision_period_s=2.0, log=None, oracle_runs=None, preview=None):
    """The plan with its calibration (``Plan.calibration``) on ``trips`` (the training
    trips), and the scores of every scale tried [TrialScore], the paper's law first
    (price_scale 0 marks it). ``oracle_runs``: the trips' OracleTrajectory on the plan's
    route, when the caller has it (the same for every plan of a scenario); computed here
    otherwise, where the plan uses it (uses_oracle_trajectory), with the paper's ECMS.
    ``decision_period_s`` and ``preview``: the ECMS the law is calibrated for
    (library_engine.drive's)."""
    from phev_ecms.equivalence import LAWS, LawSettings
    from phev_plant_sim.plant import PlantConfig
    from phev_comparison.library_engine import drive

    if not trips:
        raise ValueError('calibration needs training trips')
    paper_settings = paper_settings or LawSettings(final_soc=plan.final_soc)
    config = PlantConfig(initial_soc=initial_soc)
    kg_per_soc = kg_per_unit_soc(plan.lambda0)
    law_class = LAWS[CALIBRATED_LAW[plan.method]]
    if oracle_runs is None and uses_oracle_trajectory(plan.method, settings.reference_blend):
        # the paper ECMS's oracle runs, whatever ECMS the law is calibrated for (as plan_scenario's)
        oracle_runs = oracle_trajectory(model, plan.route, trips, initial_soc, plan.final_soc, jobs)
    reference = blended_reference(plan, oracle_runs, settings.reference_blend)

    with worker_threads(jobs) as pool:       # the compiled loop lets go of the GIL
        def results_of(make_law):
            return list(pool.map(lambda trip: drive(model, trip, make_law(), config, decision_period_s,
                                                    record=False, preview=preview).result, trips))

        paper = score_runs(results_of(lambda: LAWS[PAPER_LAW[plan.method]].from_plan(plan, paper_settings)),
                           plan.final_soc, kg_per_soc, price_scale=0.0, kp=paper_settings.kp)
        trials = []

        def trial(scale, kp):
            scale = float(scale)
            if scale <= 0.0 or any(abs(t.price_scale - scale) < 1e-9 and t.kp == kp for t in trials):
                return
            calibration = PlanCalibration(len(trips), scale, kp, settings.landing_min_m, 0.0, 0.0, 0.0, 0.0,
                                          reference)
            trials.append(score_runs(results_of(lambda: law_class(plan, calibration)), plan.final_soc, kg_per_soc,
                                     scale, kp))
            if log:
                log(f"    price scale {scale:.3f}, kp {kp:g}: fuel at x_f {trials[-1].fuel_at_target_kg:.4f} kg, "
                    f"objective {trials[-1].objective_kg:.4f} kg, final SoC "
                    f"{', '.join(f'{x:.3f}' for x in trials[-1].final_socs)}")

        search_gains(trial, lambda: trials, settings)
    best = min(trials, key=lambda t: t.objective_kg)
    calibration = PlanCalibration(
        trips=len(trips), price_scale=best.price_scale, kp=best.kp, landing_min_m=settings.landing_min_m,
        fuel_before_kg=paper.fuel_at_target_kg, fuel_after_kg=best.fuel_at_target_kg,
        final_soc_before=float(np.mean(paper.final_socs)), final_soc_after=float(np.mean(best.final_socs)),
        soc_reference=reference)
    return replace(plan, calibration=calibration), [paper] + trials


def oracle_trajectory_line(oracle_runs, blend):
    """One line on the training trips' oracle trajectory."""
    landed = sum(oracle_runs.landed)
    text = (f"oracle trajectory: {landed} of {len(oracle_runs.landed)} training trips land at a constant lambda* "
            f"({', '.join(f'{lam:.3f}' for lam in oracle_runs.lambda_stars)} EUR per unit SoC)")
    return text + (f"; the calibrated SoC-reference laws pull to {1 - blend:g} x the plan's reference + {blend:g} x "
                   f"their mean" if landed else "; the calibrated laws pull to the plan's own reference")


def calibration_line(plan):
    """One line on a plan's calibration, for ``commute`` and ``calibrate``."""
    c = plan.calibration
    if c is None:
        return f"plan {plan.method}: not calibrated"
    change = (c.fuel_after_kg / c.fuel_before_kg - 1.0) * 100.0 if c.fuel_before_kg > 0 else 0.0
    reference = "the plan's blended with the oracle trajectory" if c.soc_reference else "the plan's"
    return (f"calibrated {plan.method} on {c.trips} training trips: price scale {c.price_scale:.3f}, kp {c.kp:g}, "
            f"landing from {c.landing_min_m:.0f} m; training fuel at x_f {c.fuel_before_kg:.4f} -> "
            f"{c.fuel_after_kg:.4f} kg ({change:+.1f} %), mean final SoC {c.final_soc_before:.4f} -> "
            f"{c.final_soc_after:.4f}; reference: {reference}")


def write_calibration_scores(path, trials):
    """The calibration's grid and scores: one row per price scale and gain (scale 0: the
    paper's law, with its own kp)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ['price_scale,fuel_at_x_f_kg,objective_kg,final_socs,kp']
    lines += [f"{t.price_scale:.4f},{t.fuel_at_target_kg:.5f},{t.objective_kg:.5f},"
              f"{' '.join(f'{x:.4f}' for x in t.final_socs)},{t.kp:g}" for t in trials]
    path.write_text('\n'.join(lines) + '\n')
