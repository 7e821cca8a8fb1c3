"""The paper's claim and the calibrated plans' own as measurable targets, each with its
margin, and the price of charge per trip (the oracle's lambda* beside each plan's lambda0)."""

import math

from phev_comparison.report.reading import BOUND, ORACLE, STRATEGY_LABELS, STRATEGY_ORDER
from phev_comparison.report.summary import change
from phev_core.charge_balance import SOC_TARGET_TOLERANCE

PRECOMPUTED = ('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'cost_to_go_pi', 'soc_ref_detailed_cal',
               'soc_ref_simplified_cal', 'cost_to_go_cal', 'cost_to_go_expected_cal')


# the cost-to-go results against the SoC-reference result of the same kind (the paper's laws,
# the calibrated laws): within 1.5 % of each other is the target (the paper: 5.45 vs 5.41 kg)
SOC_REF_VS_COST_TO_GO = (('cost_to_go', 'soc_ref_detailed'), ('cost_to_go_pi', 'soc_ref_detailed'),
                         ('cost_to_go_cal', 'soc_ref_detailed_cal'),
                         ('cost_to_go_expected_cal', 'soc_ref_detailed_cal'))


def share_verdict(value, target):
    """A share (per cent) against its target: '84 % (met)', or with the miss to a tenth of a
    point, '79.6 % (MISSED by 0.4 points)' (rounded to whole per cents, a miss of 0.4 would
    read '80 % (MISSED by 0 points)'); '-' without a value."""
    if not math.isfinite(value):
        return '-'
    if value >= target:
        return f"{value:.0f} % (met)"
    return f"{value:.1f} % (MISSED by {target - value:.1f} points)"


def gap_verdict(gap, limit=1.5):
    """A fuel difference (per cent) against 'within +-limit %'."""
    return f"{gap:+.2f} % fuel at x_f ({'met' if abs(gap) <= limit else f'MISSED by {abs(gap) - limit:.2f} points'}; " \
           f"target within {limit:g} %)"


def targets_text(runs, table, trips):
    """The paper's claim as measurable targets, each with its margin: every precomputed
    strategy beats CDCS on charge-corrected fuel on every trip; >= 70 % of the hindsight
    bound's fuel saving and >= 60 % of its Ah saving; the SoC-reference and cost-to-go
    results within 1.5 % of each other (the paper: 5.45 vs 5.41 kg), the paper's laws and
    the calibrated ones each; and the calibrated plans' own: every trip within 0.005 of x_f, >= 80 %
    of the constant-lambda oracle's saving per route and >= 60 % on every trip."""
    if 'cdcs' not in table:
        return ''
    cdcs = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == 'cdcs' and r.trip in trips}
    oracle = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == ORACLE and r.trip in trips}
    lines = ['', '', '## Targets (the paper\'s claim; the calibrated plans\': >= 80 % of the oracle\'s saving)', '']
    for strategy in (s for s in PRECOMPUTED if s in table):
        row = table[strategy]
        mine = {r.trip: r.fuel_corrected_kg for r in runs if r.strategy == strategy and r.trip in trips}
        beaten = sum(1 for trip in mine if trip in cdcs and mine[trip] < cdcs[trip])
        landed = [r for r in runs if r.strategy == strategy and r.trip in trips
                  and abs(r.final_soc - r.final_soc_target) <= SOC_TARGET_TOLERANCE]
        per_trip = [(cdcs[t] - mine[t]) / (cdcs[t] - oracle[t]) * 100.0 for t in mine
                    if t in cdcs and t in oracle and cdcs[t] - oracle[t] > 0]
        lowest = f"{share_verdict(min(per_trip), 60)} (target >= 60 %)" if per_trip else '-'
        lines.append(f"- {STRATEGY_LABELS[strategy]}: beats CDCS on {beaten} of {len(mine)} trips"
                     f"{'' if beaten == len(mine) else ' (MISSED)'}; ends within {SOC_TARGET_TOLERANCE} of x_f on "
                     f"{len(landed)} of {len(mine)}{'' if len(landed) == len(mine) else ' (MISSED)'}; share of the "
                     f"oracle's fuel saving {share_verdict(row['oracle_share_fuel'], 80)} (target >= 80 %), lowest "
                     f"per trip {lowest}; share of the bound's fuel saving "
                     f"{share_verdict(row['bound_share_fuel'], 70)} (target >= 70 %), of its Ah saving "
                     f"{share_verdict(row['bound_share_ah'], 60)} (target >= 60 %)")
    for strategy, reference in SOC_REF_VS_COST_TO_GO:
        if strategy in table and reference in table:
            gap = change(table[strategy]['fuel_corrected_kg'], table[reference]['fuel_corrected_kg'])
            lines.append(f"- {STRATEGY_LABELS[strategy]} vs {STRATEGY_LABELS[reference]}: {gap_verdict(gap)}")
    if BOUND not in table:
        lines.append('- no hindsight bound for every trip of the table: shares not computed')
    return '\n'.join(lines)


def price_of_charge_text(runs, trips):
    """The oracle's lambda* per trip beside each plan's lambda0 (EUR per unit SoC): a plan
    whose lambda0 is less negative than lambda* prices charge too cheaply (spends it early)."""
    oracles = sorted((r for r in runs if r.strategy == ORACLE), key=lambda r: r.trip)
    if not oracles:
        return ''
    lines = ['', '', '## Price of charge (EUR per unit SoC)', '',
             '| trip | oracle lambda* | oracle final SoC | ' + ' | '.join(
                 f"{STRATEGY_LABELS[s]} lambda0" for s in STRATEGY_ORDER
                 if any(r.strategy == s and math.isfinite(r.law_lambda0) for r in runs)) + ' |']
    planned = [s for s in STRATEGY_ORDER if any(r.strategy == s and math.isfinite(r.law_lambda0) for r in runs)]
    lines.append('|' + '---|' * (3 + len(planned)))
    for o in oracles:
        lambdas = []
        for strategy in planned:
            run = next((r for r in runs if r.strategy == strategy and r.trip == o.trip), None)
            lambdas.append(f"{run.law_lambda0:.3f}" if run is not None and math.isfinite(run.law_lambda0) else '-')
        lines.append(f"| {o.trip}{'' if o.trip in trips else ' (not in the table)'} | {o.lambda_star:.3f} "
                     f"| {o.final_soc:.4f}{'' if not o.problem else ' (' + o.problem + ')'} | "
                     + ' | '.join(lambdas) + ' |')
    return '\n'.join(lines)
