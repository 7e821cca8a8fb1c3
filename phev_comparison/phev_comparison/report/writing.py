"""Writing the report: report.md (the table, what was left out and why, the targets, the
price of charge, the loss ledger, the engine use against the bound, every run, the notes),
report.csv and the figures."""

import csv
import math
from pathlib import Path

from phev_comparison.report.figures import plot_figures
from phev_comparison.report.reading import BOUND, STRATEGY_LABELS, STRATEGY_ORDER, TABLE_ORDER, YARDSTICKS
from phev_comparison.report.summary import (FUEL_MODES, LOSSES, change, engine_use, ledger_totals, share,
                                            systematic_misses)
from phev_comparison.report.targets import price_of_charge_text, targets_text
from phev_core.charge_balance import SOC_TARGET_TOLERANCE
from phev_core.output import write_atomically
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG
from phev_plant_sim.plant import FUEL_LHV_J_PER_KG, EnergyLedger


def format_table(table, scenario='', synthetic=False, flagged=()):
    base = table.get('cdcs')
    title = (f"Simulation results{' - ' + scenario if scenario else ''}{', SYNTHETIC trips' if synthetic else ''} "
             f"({max((row['runs'] for row in table.values()), default=0)} validation trips, like for like)")
    lines = [title, '',
             '| strategy | runs | Ah throughput | fuel kg | fuel kg at x_f | final SoC (mean) | '
             'C-rate (mean) | cost EUR '
             '| engine starts | speed RMS km/h | plan s | plan bytes | fuel at x_f vs CDCS | per trip (mean +- sd) '
             '| Ah vs CDCS | share of the oracle\'s fuel saving | share of the bound\'s fuel saving '
             '| share of its Ah saving |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for strategy, row in table.items():
        fuel_change = f"{change(row['fuel_corrected_kg'], base['fuel_corrected_kg']):+.1f} %" if base else '-'
        ah_change = f"{change(row['ah_throughput'], base['ah_throughput']):+.1f} %" if base else '-'
        mean, sd = row['per_trip_change']
        per_trip = f"{mean:+.1f} +- {sd:.1f} %" if base and math.isfinite(mean) else '-'
        label = STRATEGY_LABELS.get(strategy, strategy) + (' (MISSES x_f on every trip)' if strategy in flagged else '')
        lines.append(f"| {label} | {row['runs']} of {row['ran']} "
                     f"| {row['ah_throughput']:.1f} | {row['fuel_kg']:.3f} | {row['fuel_corrected_kg']:.3f} "
                     f"| {row['final_soc']:.3f} | {row['c_rate']:.2f} | {row['cost_eur']:.3f} | {row['engine_starts']} "
                     f"| {row['speed_rms_kmh']:.2f} | {row['plan_solve_s']:.2f} | {row['plan_bytes']} "
                     f"| {fuel_change} | {per_trip} | {ah_change} | {share(row['oracle_share_fuel'])} "
                     f"| {share(row['bound_share_fuel'])} | {share(row['bound_share_ah'])} |")
    return '\n'.join(lines)


def model_agreement(run):
    """The quasi-static model's fuel and Ah along the run against the plant's, in %, and its
    net SoC drop minus the plant's (the quantity the planners trade)."""
    if not math.isfinite(run.model_fuel_kg):
        return '-'
    fuel = f"{change(run.model_fuel_kg, run.fuel_kg):+.1f} %" if run.fuel_kg > 0 else 'no fuel'
    return (f"{fuel}, {change(run.model_ah_throughput, run.ah_throughput):+.1f} %, "
            f"{run.model_soc_drop - run.plant_soc_drop:+.4f}")


def ledger_text_table(runs, trips):
    """The loss ledger per strategy over the table's trips: where the fuel went (kg, by what
    the engine was doing), the engine's mean efficiency while on, the drivetrain's losses
    (MJ) and Ah; from the plant's EnergyLedger of each run (the bound's DP has none: its
    replay in the plant stands for it)."""
    lines = ['', '', f"## Loss ledger (the plant's energy ledger, summed over the {len(trips)} trips of the table)", '',
             '| strategy | ' + ' | '.join(f"fuel {heading} kg" for heading, _ in FUEL_MODES)
             + ' | engine efficiency while on | ' + ' | '.join(f"{heading} MJ" for heading, _ in LOSSES)
             + ' | Ah | balance: supplied - accounted |',
             '|---' * (len(FUEL_MODES) + len(LOSSES) + 4) + '|']
    for strategy in TABLE_ORDER:
        total = ledger_totals(runs, strategy, trips)
        if total is None:
            continue
        ah = sum(r.ah_throughput for r in runs if r.strategy == strategy and r.trip in trips)
        fuel = [getattr(total, name) / FUEL_LHV_J_PER_KG for _, name in FUEL_MODES]
        losses = [sum(getattr(total, name) for name in names) / 1e6 for _, names in LOSSES]
        balance = (total.supplied - total.accounted) / total.supplied * 100 if total.supplied else math.nan
        efficiency = total.engine_efficiency
        efficiency = f"{efficiency * 100:.1f} %" if math.isfinite(efficiency) else '-'
        lines.append(f"| {STRATEGY_LABELS.get(strategy, strategy)} | " + ' | '.join(f"{x:.3f}" for x in fuel)
                     + f" | {efficiency} | " + ' | '.join(f"{x:.2f}" for x in losses)
                     + f" | {ah:.1f} | {balance:+.3f} % |")
    return '\n'.join(lines) if len(lines) > 5 else ''


def engine_use_text_table(runs, trips):
    """Each strategy's engine use beside the bound's, in 1 s stages over the table's trips
    (summary.engine_use): when it ran the engine, not only how much fuel that took."""
    lines = ['', '', f"## Engine use against the bound (1 s stages, over the {len(trips)} trips of the table)", '',
             "| strategy | engine on, % of the time | wheel torque demand while on, N m (mean) | "
             "of the bound's engine-on seconds, on too | of its own engine-on seconds, the bound's off |",
             '|---|---|---|---|---|']
    for strategy in TABLE_ORDER:
        use = engine_use(runs, strategy, trips)
        if use is None:
            continue
        lines.append(f"| {STRATEGY_LABELS.get(strategy, strategy)} | {use['on_share']:.1f} % "
                     f"| {use['demand_while_on_nm']:.0f} | "
                     + ('-' if strategy == BOUND else share(use['bound_on_share'])) + ' | '
                     + ('-' if strategy == BOUND else share(use['own_on_bound_off'])) + ' |')
    return '\n'.join(lines) if len(lines) > 6 else ''


def write_report(out_dir, runs, table, excluded, kg_per_soc, scenario='', never_ran=(), synthetic=False,
                 bounds_missing=None):
    """report.md, report.csv and the figures; ``excluded`` and ``kg_per_soc`` as returned
    by ``headline_trips`` and ``charge_balance``."""
    out_dir = Path(out_dir)
    flagged = systematic_misses([r for r in runs if r.strategy not in YARDSTICKS])
    text = format_table(table, scenario, synthetic, flagged)
    if flagged:
        text += '\n\nMISSES x_f ON EVERY TRIP (kept in the table over the same trips, fuel corrected from its final ' \
                'SoC, flagged):\n' + '\n'.join(
                    f"- {STRATEGY_LABELS.get(s, s)}: final SoC " + ', '.join(
                        f"{r.final_soc:.3f}" for r in sorted(runs, key=lambda r: r.trip)
                        if r.strategy == s and r.complete)
                    + f" against x_f - {SOC_TARGET_TOLERANCE}" for s in sorted(flagged))
    if excluded:
        text += '\n\nLEFT OUT OF THE TABLE (like for like; listed, not hidden):\n' + '\n'.join(
            f"- {trip}: {reason}" for trip, reason in excluded.items())
    strategies_missing = [s for s in STRATEGY_ORDER if any(r.strategy == s for r in runs) and s not in table]
    if never_ran or strategies_missing:
        text += '\n\n' + '\n'.join(
            ([f"NOT IN THE TABLE: {', '.join(STRATEGY_LABELS[s] for s in strategies_missing)} (no complete run)"]
             if strategies_missing else []) +
            ([f"NEVER RAN: {', '.join(never_ran)}"] if never_ran else []))
    if bounds_missing:
        text += '\n\nNO HINDSIGHT BOUND for ' + '; '.join(f"{trip}: {why}" for trip, why in bounds_missing.items())
    text += targets_text(runs, table, [t for t in {r.trip for r in runs} if t not in excluded])
    text += price_of_charge_text(runs, [t for t in {r.trip for r in runs} if t not in excluded])
    text += ledger_text_table(runs, sorted(t for t in {r.trip for r in runs} if t not in excluded))
    text += engine_use_text_table(runs, sorted(t for t in {r.trip for r in runs} if t not in excluded))
    failed = [r for r in runs if not r.complete]
    details = ['', '## Runs', '', '| run | trip | km | min | fuel kg | final SoC | Ah | C-rate | cost EUR | starts '
               '| speed RMS km/h | faults | model vs plant: fuel, Ah, net SoC drop | status |',
               '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in sorted(runs,
                    key=lambda r: (r.trip, STRATEGY_ORDER.index(r.strategy) if r.strategy in STRATEGY_ORDER else 9)):
        details.append(f"| {r.name} | {r.trip} | {r.distance_km:.2f} | {r.duration_s / 60:.1f} | {r.fuel_kg:.3f} "
                       f"| {r.final_soc:.3f} | {r.ah_throughput:.2f} | {r.mean_c_rate:.2f} | {r.cost_eur:.3f} "
                       f"| {r.engine_starts} | {r.speed_rms_kmh:.2f} | {r.fault_steps} | {model_agreement(r)} "
                       f"| {'complete' if r.complete else 'FAILED: ' + r.problem} |")
    jammed = [r for r in runs if r.after_jam]
    if jammed:
        details += ['', '## Disturbance (paper Sec. 6)', '',
                    f"Standstill from {jammed[0].jam[0]:.0f} s to {jammed[0].jam[1]:.0f} s at "
                    f"{jammed[0].jam[2]:.0f} m.",
                    '',
                    '| run | SoC at the end of the jam | fuel after the jam kg | SoC charged by the engine after it |',
                    '|---|---|---|---|']
        for r in jammed:
            a = r.after_jam
            details.append(f"| {r.name} | {a['soc_at_jam_end']:.3f} | {a['fuel_after_kg']:.3f} | "
                           f"{a['engine_charge_soc']:.4f} |")
    notes = ['', 'Fuel at 2.35 EUR/kg (1.75 EUR/l, 0.745 kg/l), electricity at 0.12 EUR/kWh of net battery energy. '
             f"C-rate: mean |I| / {runs[0].capacity_ah:g} Ah over the trip. "
             'Figures: fig_speed.png, fig_soc_reference.png, fig_soc.png, fig_ledger.png.',
             f"Like for like: the table sums only the trips every strategy completed without ending more than "
             f"{SOC_TARGET_TOLERANCE} below its plan's x_f. Fuel at x_f = fuel + (x_f - final SoC) |lambda0| / "
             f"{FUEL_PRICE_EUR_PER_KG:.2f} EUR/kg, lambda0 of the detailed plan ({kg_per_soc:.3f} kg per unit "
             "SoC here): the fuel that recharges a deficit (a surplus is credited); the % against CDCS use it.",
             "Hindsight bound: the DP (Sec. 3.2) on each validation trip exactly as driven (1 s stages, standstill "
             "kept, restart fuel per start), each stage costed with the plant's own physics (fuel map, completed "
             "motor loss map with the idle inverter, nonlinear OCV, aux and converter; phev_planner.plant_physics). "
             "The engine runs in the plant's own gear of each stage (the shift schedule on this trip, "
             "phev_plant_sim.replay.gear_schedule): no controller in the plant chooses its gear. Its freedoms "
             "beyond a causal controller: the whole trip known, a decision every 1 s (the paper's ECMS decides the "
             "engine every 2 s, the preview ECMS every 1 s), no engine torque lag, the logged speed itself. Share of "
             "the bound's saving = (CDCS - strategy) / (CDCS - bound), on "
             "fuel at x_f and on Ah.",
             "CDCS (the baseline): charge depleting at lambda 0 down to x_f + 0.025, then charge sustaining with "
             "the PI on x_f from the vehicle's own price of charge (the ECMS's cdcs_lambda0; -5.41 for the Table 1 "
             "vehicle: the constant lambda that sustains charge over WLTC class 3b, `cycle --mode cs-lambda`), "
             "the same on every route and whatever the plan (the paper's CDCS took the detailed plan's lambda0). "
             "The price each run's law started from is in its bag's custom data (phev.law_lambda0).",
             "Bound replayed: the bound's decisions per 1 s stage (engine on/off, engine torque, inverter idle) "
             "driven feed-forward through the plant at 100 Hz (phev_plant_sim.replay): the motor takes the rest of "
             "each step's demand, the engine torque is sent one torque lag ahead. Its fuel at x_f beside the "
             "bound's shows the bound is reachable; what separates them is the demand within a stage (the DP "
             "costs its mean), the driver's speed error, the torque lag and the gear where the plant shifts within "
             "a stage.",
             "Loss ledger: the plant's energy ledger per run (phev_plant_sim.plant.EnergyLedger). Fuel by what the "
             "engine did in each 10 ms step: the car at a stop; moving with the battery charging (the load point "
             "shifted up); moving with the motor assisting from the battery; the engine alone (the rest); restarts. "
             "Engine efficiency while on: its shaft work over the fuel it burnt running (restarts excluded). The "
             "balance column is (fuel + battery chemical energy - every loss, aux, road load and kinetic change) / "
             "supplied.",
             "Engine use against the bound: each run's engine state in 1 s stages (on where it ran most of the "
             "stage's steps) beside the bound's decision of the same stage; the demand is the driver's wheel torque "
             "in the trip's CDCS run, the same for every row. A strategy that runs the engine at a lower demand than "
             "the bound spends its engine time where the engine is less efficient and charges the battery there "
             "(the ledger's charging fuel).",
             "Constant-lambda oracle: the ECMS in the plant with one constant lambda per trip and no feedback, "
             "lambda* found by bisection so that the trip ends within 0.002 of x_f (phev_ecms.oracle; where a jump of "
             "the final SoC leaves no such lambda, the closest run above x_f, flagged in the price-of-charge table). "
             "Share of its saving = (CDCS - strategy) / (CDCS - oracle), on fuel at x_f.",
             "Model vs plant (per run): the quasi-static planning model evaluated at the run's own operating points "
             "(phev_plant_sim.model_check): its fuel and Ah against the plant's, and its net SoC drop minus the "
             "plant's."]
    if failed:
        notes.append(f"{len(failed)} run(s) did not complete and are left out of the table above.")
    write_atomically(out_dir / 'report.md',
                     lambda path: path.write_text(text + '\n' + '\n'.join(details + notes) + '\n'))
    write_atomically(out_dir / 'report.csv', lambda path: write_csv(path, runs))
    plot_figures(out_dir, runs)
    return text


def write_csv(path, runs):
    """report.csv: one row per run (and per yardstick)."""
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['run', 'strategy', 'trip', 'complete', 'distance_km', 'duration_s', 'ah_throughput',
                         'fuel_kg', 'final_soc', 'mean_c_rate', 'cost_eur', 'engine_starts', 'speed_rms_kmh',
                         'fault_steps', 'plan_solve_s', 'plan_bytes', 'problem', 'final_soc_target',
                         'fuel_corrected_kg', 'misses_final_soc', 'model_fuel_kg', 'model_ah_throughput',
                         'model_soc_drop', 'plant_soc_drop', 'plan_lambda0', 'lambda_star']
                        + [f"ledger_{name}_j" for name in EnergyLedger.__dataclass_fields__]
                        + ['engine_efficiency_on'])
        for r in runs:
            number = lambda x: f'{x:.9g}'
            writer.writerow([r.name, r.strategy, r.trip, r.complete, number(r.distance_km), number(r.duration_s),
                             number(r.ah_throughput), number(r.fuel_kg), number(r.final_soc), number(r.mean_c_rate),
                             number(r.cost_eur), r.engine_starts, number(r.speed_rms_kmh), r.fault_steps,
                             number(r.plan_solve_s), r.plan_bytes, r.problem, number(r.final_soc_target),
                             number(r.fuel_corrected_kg), r.misses_target, number(r.model_fuel_kg),
                             number(r.model_ah_throughput), number(r.model_soc_drop), number(r.plant_soc_drop),
                             number(r.plan_lambda0), number(r.lambda_star)]
                            + ([number(getattr(r.ledger, name)) for name in EnergyLedger.__dataclass_fields__]
                               + [number(r.ledger.engine_efficiency)] if r.ledger is not None
                               else [''] * (len(EnergyLedger.__dataclass_fields__) + 1)))
