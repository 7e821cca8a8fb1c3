"""The constant-lambda oracle: the best this ECMS can do in the plant with one number per trip.

The ECMS of Sec. 5.1 with a constant equivalence factor (no feedback, no plan) driven in
the plant, lambda chosen in hindsight by bisection so that the trip ends at x_f. It is a
yardstick between CDCS and the hindsight bound: a causal controller that knows the one
right price of charge for this trip. A precomputed strategy that reaches most of its
saving prices charge about right on average; one that beats it prices charge better than
any single number does (the bound's DP is the limit of that).

A more negative lambda makes charge dearer, so the final SoC rises as lambda falls (not
strictly: engine decisions switch, so it can jump). The search first runs lambda = 0 (if
free charge already ends at x_f there is nothing to price), then brackets x_f from a
starting price (``lambda_guess``) in steps that double, and closes the bracket
[lambda_low, lambda_high] (final SoC above x_f at lambda_low, below at lambda_high) by
Brent's method (scipy.optimize.brentq). It stops when a run ends within ``tolerance`` of x_f; where a jump
leaves no lambda that does (the bracket narrows below ``lambda_resolution``: on hilly_cd
trip_059 the final SoC jumps from 0.271 to 0.353 between lambda = -5.740 and -5.750, one
long engine-on stretch charging or not), the run closest above x_f is taken and flagged.
The start only decides how many runs it takes; any lambda it returns within the tolerance
lands there.
"""

import time
from dataclasses import asdict, dataclass

from scipy.optimize import brentq

from phev_ecms import ecms_core as core
from phev_ecms.equivalence import CompiledLaw

ORACLE_TOLERANCE = 0.002      # the oracle's run ends within this of x_f


class _Landed(Exception):
    """A run ended within the tolerance of x_f: the root search stops there."""

    def __init__(self, lam, result):
        super().__init__(lam)
        self.lam, self.result = lam, result


class ConstantLambdaLaw(CompiledLaw):
    """lambda = lambda0 at every step (the SoC-reference law's arithmetic with zero gains;
    the reference is never read)."""

    name = 'constant_lambda'
    strategy_id = core.LAW_SOC_REFERENCE

    def __init__(self, lambda0, route=None):
        """``route``: a route model (phev_core.route_model.RouteModel) for an ECMS with a
        preview of the route ahead (ecms_core.preview_advantage); its price stays lambda0."""
        self.lambda0 = float(lambda0)
        self._compile(route, kp=0.0, ki=0.0, integral_limit=0.0, lambda0=self.lambda0,
                      reference=([0.0, 1.0], [0.0, 0.0]))


@dataclass(frozen=True)
class OracleResult:
    trip: str
    lambda_star: float            # EUR per unit SoC
    fuel_kg: float
    final_soc: float
    final_soc_target: float
    ah_throughput: float
    mean_c_rate: float
    engine_starts: int
    cost_eur: float
    speed_rms_kmh: float
    within_tolerance: bool        # ends within ORACLE_TOLERANCE of x_f
    runs: int
    seconds: float
    energy: dict = None           # the run's energy ledger (phev_plant_sim EnergyLedger fields, J)

    def as_dict(self):
        return asdict(self)


def constant_lambda_oracle(drive, final_soc, trip='', tolerance=ORACLE_TOLERANCE, lambda_range=(-30.0, 0.0),
                           lambda_resolution=1e-4, max_runs=40, lambda_guess=-5.5, first_step=0.25, route=None):
    """The oracle of one trip. ``drive(law)`` runs the trip in the plant with the ECMS
    following ``law`` and returns its result (fuel_kg, final_soc, ah_throughput,
    mean_c_rate, engine_starts, cost_eur, speed_rms_error_mps, as phev_plant_sim's TripResult).
    ``route``: the route model the laws lend an ECMS with a preview (ConstantLambdaLaw)."""
    start = time.perf_counter()
    runs = []

    def run(lam):
        """The trip at ``lam``: its result and its miss, final SoC - x_f."""
        result = drive(ConstantLambdaLaw(lam, route))
        runs.append((lam, result))
        return result, result.final_soc - final_soc

    def finish(lam, result):
        return OracleResult(trip, float(lam), result.fuel_kg, result.final_soc, final_soc, result.ah_throughput,
                            result.mean_c_rate, int(result.engine_starts), result.cost_eur,
                            result.speed_rms_error_mps * 3.6, abs(result.final_soc - final_soc) <= tolerance,
                            len(runs), time.perf_counter() - start,
                            asdict(result.energy) if hasattr(result, 'energy') else None)

    lowest, highest = lambda_range                  # charge dearest at lowest, free at highest
    at_high, miss_high = run(highest)
    if at_high.final_soc >= final_soc - tolerance:
        return finish(highest, at_high)             # x_f is met with free charge: nothing to price
    # bracket x_f from the guess: low ends above x_f, high below (the run at highest is below)
    low, miss_low, high = None, None, highest
    lam, step = min(max(lambda_guess, lowest), highest), first_step
    while True:
        result, miss = run(lam)
        if abs(miss) <= tolerance:
            return finish(lam, result)
        if miss > 0.0:
            low, miss_low = lam, miss
            if high != highest or lam + step >= highest:
                break                               # a probe found the end below, or the run at highest is it
            lam = lam + step                        # look for a nearer end below x_f
        else:
            high, miss_high = lam, miss
            if low is not None:
                break
            if lam <= lowest:
                return finish(lam, result)          # even the dearest charge misses x_f (flagged)
            lam = max(lam - step, lowest)
        step *= 2.0
    # close it by Brent's method (scipy's brentq), stopping at the first run within the tolerance
    ends = {low: miss_low, high: miss_high}         # the bracket's runs, not driven again

    def miss_or_land(lam):
        if lam in ends:
            return ends[lam]
        result, miss = run(lam)
        if abs(miss) <= tolerance:
            raise _Landed(lam, result)
        return miss

    try:
        brentq(miss_or_land, low, high, xtol=lambda_resolution, maxiter=max(1, max_runs - len(runs)), disp=False)
    except _Landed as landed:
        return finish(landed.lam, landed.result)
    above = [(lam, r) for lam, r in runs if r.final_soc >= final_soc - tolerance]
    lam, result = min(above, key=lambda item: item[1].final_soc)
    return finish(lam, result)
