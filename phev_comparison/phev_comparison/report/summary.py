"""The comparison summarised like for like: fuel charge-balanced to x_f, the trips every
strategy completed, per strategy totals and means with the change against CDCS and the
shares of the oracle's and the bound's savings, the loss ledger summed per strategy, and
each strategy's engine use beside the bound's."""

import math

import numpy as np

from phev_comparison.report.reading import BOUND, ORACLE, TABLE_ORDER, YARDSTICKS
from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc, misses_target
from phev_plant_sim.plant import EnergyLedger


def charge_balance(runs):
    """Fuel corrected to the final SoC target, the same way for every run of a comparison:
    fuel + (x_f - x_end) |lambda0| / fuel price, with lambda0 (EUR per unit SoC) of the
    detailed plan, i.e. the plan's marginal cost of charge turned into fuel at the fuel
    price (a deficit costs the fuel that recharges it; a surplus is credited). Returns the
    factor in kg per unit SoC (nan without a plan)."""
    lambdas = [r.plan_lambda0 for r in runs if r.plan_method == 'detailed' and math.isfinite(r.plan_lambda0)] or \
              [r.plan_lambda0 for r in runs if math.isfinite(r.plan_lambda0) and r.plan_lambda0 < 0]
    factor = kg_per_unit_soc(lambdas[0]) if lambdas else math.nan
    for r in runs:
        if r.complete and math.isfinite(factor) and math.isfinite(r.final_soc_target):
            r.fuel_corrected_kg = fuel_at_target(r.fuel_kg, r.final_soc, r.final_soc_target, factor)
            r.misses_target = misses_target(r.final_soc, r.final_soc_target)
    return factor


def systematic_misses(runs):
    """Strategies that end below x_f on every trip they completed (two or more): a property
    of the strategy, not of a trip, so they do not take trips out of the table; they stay in
    it over the same trips, fuel charge-corrected and flagged."""
    strategies = {r.strategy for r in runs}
    return {s for s in strategies
            if sum(r.complete for r in runs if r.strategy == s) >= 2
            and all(r.misses_target for r in runs if r.strategy == s and r.complete)}


def headline_trips(runs):
    """Trips that enter the comparison: complete for every strategy that ran, none of its
    runs missing x_f (but for ``systematic_misses``). Returns (trips, {excluded trip: reason})."""
    strategies = {r.strategy for r in runs}
    flagged = systematic_misses(runs)
    trips, excluded = [], {}
    for trip in sorted({r.trip for r in runs}):
        mine = {r.strategy: r for r in runs if r.trip == trip}
        reasons = [f"{s}: {'no run' if s not in mine else 'incomplete'}" for s in sorted(strategies)
                   if s not in mine or not mine[s].complete]
        reasons += [f"{r.strategy} ends at SoC {r.final_soc:.3f}, below x_f = {r.final_soc_target:.2f}"
                    for r in mine.values() if r.complete and r.misses_target and r.strategy not in flagged]
        if reasons:
            excluded[trip] = '; '.join(reasons)
        else:
            trips.append(trip)
    return trips, excluded


def summarise(runs, trips):
    """Per strategy: totals and means over the headline ``trips`` (like for like), the
    charge-corrected fuel (``charge_balance`` done), the per-trip change of corrected
    fuel against CDCS, and the share of the hindsight bound's saving (where the bound
    covers every headline trip)."""
    base = {r.trip: r for r in runs if r.strategy == 'cdcs' and r.trip in trips}
    table = {}
    for strategy in TABLE_ORDER:
        done = [r for r in runs if r.strategy == strategy and r.trip in trips]
        if not done:
            continue
        per_trip = [change(r.fuel_corrected_kg, base[r.trip].fuel_corrected_kg) for r in done if r.trip in base]
        table[strategy] = {
            'runs': len(done),
            'ran': sum(1 for r in runs if r.strategy == strategy),
            'ah_throughput': sum(r.ah_throughput for r in done),
            'fuel_kg': sum(r.fuel_kg for r in done),
            'fuel_corrected_kg': sum(r.fuel_corrected_kg for r in done),
            'per_trip_change': ((float(np.mean(per_trip)), float(np.std(per_trip))) if per_trip
                                else (math.nan, math.nan)),
            'final_soc': float(np.mean([r.final_soc for r in done])),
            'c_rate': float(np.mean([r.mean_c_rate for r in done])),
            'cost_eur': sum(r.cost_eur for r in done),
            'engine_starts': sum(r.engine_starts for r in done),
            'speed_rms_kmh': float(np.sqrt(np.mean([r.speed_rms_kmh ** 2 for r in done]))),
            'plan_solve_s': done[0].plan_solve_s if strategy not in YARDSTICKS else sum(r.plan_solve_s for r in done),
            'plan_bytes': done[0].plan_bytes,
        }
    for yardstick in YARDSTICKS:
        if yardstick in table and table[yardstick]['runs'] < len(trips):
            del table[yardstick]            # not like for like: the report says which trips lack one
    bound, oracle, cdcs = table.get(BOUND), table.get(ORACLE), table.get('cdcs')
    for row in table.values():
        row['bound_share_fuel'] = row['bound_share_ah'] = row['oracle_share_fuel'] = math.nan
        if cdcs is None:
            continue
        if bound is not None:
            fuel_saving = cdcs['fuel_corrected_kg'] - bound['fuel_corrected_kg']
            ah_saving = cdcs['ah_throughput'] - bound['ah_throughput']
            if fuel_saving > 0:
                row['bound_share_fuel'] = (cdcs['fuel_corrected_kg'] - row['fuel_corrected_kg']) / fuel_saving * 100
            if ah_saving > 0:
                row['bound_share_ah'] = (cdcs['ah_throughput'] - row['ah_throughput']) / ah_saving * 100
        if oracle is not None and cdcs['fuel_corrected_kg'] - oracle['fuel_corrected_kg'] > 0:
            row['oracle_share_fuel'] = ((cdcs['fuel_corrected_kg'] - row['fuel_corrected_kg'])
                                        / (cdcs['fuel_corrected_kg'] - oracle['fuel_corrected_kg']) * 100)
    return table


def change(value, base):
    return (value - base) / base * 100.0 if base else math.nan


def share(value):
    return f"{value:.0f} %" if math.isfinite(value) else '-'


# The loss ledger's columns: (heading, EnergyLedger fields summed, unit): fuel by what the
# engine did in kg, the drivetrain's losses in MJ
FUEL_MODES = (('at standstill', 'fuel_standstill'), ('charging', 'fuel_charging'), ('engine only', 'fuel_engine_only'),
              ('motor assisting', 'fuel_assist'), ('starts', 'fuel_starts'))


LOSSES = (('motor and inverter', ('motor_loss',)), ('battery resistive', ('battery_resistive_loss',)),
          ('brakes', ('brake_dissipation',)), ('clutch', ('clutch_loss',)),
          ('gearbox and final drive', ('gearbox_loss', 'final_drive_loss')))


def ledger_totals(runs, strategy, trips):
    """The EnergyLedger of ``strategy`` summed over ``trips`` (None unless every one has a ledger)."""
    mine = [r for r in runs if r.strategy == strategy and r.trip in trips and r.complete]
    if not mine or len(mine) < len(trips) or any(r.ledger is None for r in mine):
        return None
    names = EnergyLedger.__dataclass_fields__
    return EnergyLedger(**{name: sum(getattr(r.ledger, name) for r in mine) for name in names})


def engine_use(runs, strategy, trips):
    """How ``strategy`` used the engine over ``trips``, in 1 s stages, beside the hindsight
    bound: the share of the time it ran, the driver's mean wheel torque demand
    while it ran (each trip's demand as CDCS's run saw it, so that every strategy is
    measured on the same demand), the share of the bound's engine-on seconds it ran in too,
    and the share of its own engine-on seconds in which the bound's engine was off. None
    unless every trip has the strategy's stages and a demand; the shares with the bound are
    nan without the bound's stages."""
    mine = {r.trip: r for r in runs if r.strategy == strategy and r.trip in trips and r.complete}
    bounds = {r.trip: r for r in runs if r.strategy == BOUND and r.trip in trips and r.engine_stages is not None}
    demands = {}
    for r in sorted(runs, key=lambda r: r.strategy != 'cdcs'):
        if r.trip in trips and r.demand_stages is not None:
            demands.setdefault(r.trip, r.demand_stages)
    if not trips or set(mine) != set(trips) or any(mine[t].engine_stages is None or t not in demands for t in trips):
        return None
    seconds = on = both = bound_on = 0
    demand_on = 0.0
    for trip in trips:
        engine = mine[trip].engine_stages
        n = min(engine.size, demands[trip].size)
        engine, demand = engine[:n], demands[trip][:n]
        seconds += n
        on += int(engine.sum())
        demand_on += float(demand[engine].sum())
        if trip in bounds:
            bound = bounds[trip].engine_stages[:n]
            engine = engine[:bound.size]
            both += int(np.sum(engine & bound))
            bound_on += int(bound.sum())
    with_bound = set(bounds) == set(trips)
    return {'on_share': on / seconds * 100 if seconds else math.nan,
            'demand_while_on_nm': demand_on / on if on else math.nan,
            'bound_on_share': both / bound_on * 100 if with_bound and bound_on else math.nan,
            'own_on_bound_off': (on - both) / on * 100 if with_bound and on else math.nan}
