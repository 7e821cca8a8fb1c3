"""The report's figures: the speed profiles, the plans' SoC references, the simulated SoC
per strategy and trip (fig_soc.png), and the loss ledger as stacked bars (fig_ledger.png)."""


import numpy as np

from phev_comparison.report.reading import BOUND, BOUND_REPLAY, ORACLE, STRATEGY_LABELS, TABLE_ORDER
from phev_comparison.report.summary import FUEL_MODES, LOSSES, ledger_totals
from phev_core.output import write_atomically
from phev_plant_sim.plant import FUEL_LHV_J_PER_KG

# fig_soc.png: one colour and line style per strategy (the paper's laws solid, the calibrated
# ones dashed in their plan's colour, the preview thick, CDCS and the yardsticks their own)
SOC_STYLES = {'soc_ref_detailed': ('C0', '-', 0.9), 'soc_ref_simplified': ('C1', '-', 0.9),
              'cost_to_go': ('C2', '-', 0.9), 'cost_to_go_pi': ('C4', '-', 0.9), 'soc_ref_replan': ('C5', '-', 0.9),
              'soc_ref_detailed_cal': ('C0', '--', 1.1), 'soc_ref_simplified_cal': ('C1', '--', 1.1),
              'cost_to_go_cal': ('C2', '--', 1.1), 'cost_to_go_expected_cal': ('C8', '--', 1.1),
              'soc_ref_detailed_preview': ('C6', '-', 1.8), 'cdcs': ('C3', ':', 1.4),
              ORACLE: ('C7', '-.', 1.1), BOUND_REPLAY: ('0.35', ':', 1.1), BOUND: ('k', '--', 1.4)}


def plot_figures(out_dir, runs):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    def finish(fig, ax, path, legend_size, **labels):
        ax.set(**labels)
        if ax.get_legend_handles_labels()[0]:             # a folder of runs without traces has no lines
            ax.legend(fontsize=legend_size)
        fig.tight_layout()
        try:
            write_atomically(path, lambda temporary: fig.savefig(temporary, dpi=110, format='png'))
        finally:
            plt.close(fig)

    trips = sorted({r.trip for r in runs if r.trace})
    fig, ax = plt.subplots(figsize=(11, 4))
    for trip in trips:
        run = next(r for r in runs if r.trip == trip and r.trace)
        ax.plot(run.trace['time'] / 60, run.trace['reference_kmh'], lw=0.8, label=trip)
    finish(fig, ax, out_dir / 'fig_speed.png', 7, xlabel='time [min]', ylabel='speed [km/h]',
           title='validation trips: speed profiles (the replayed logs)')

    fig, ax = plt.subplots(figsize=(11, 4))
    for k, strategy in enumerate(('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'soc_ref_detailed_cal',
                                  'soc_ref_simplified_cal', 'cost_to_go_cal')):
        run = next((r for r in runs if r.strategy == strategy and r.reference), None)
        if run is not None and len(run.reference['soc']):
            ax.plot(run.reference['position_km'][:len(run.reference['soc'])], run.reference['soc'],
                    color=f'C{k % 3}', ls='--' if k >= 3 else '-',
                    label={'cost_to_go': 'DP optimal trajectory'}.get(strategy, STRATEGY_LABELS[strategy]))
    finish(fig, ax, out_dir / 'fig_soc_reference.png', 8, xlabel='distance [km]', ylabel='SoC',
           title="SoC references of the plans (dashed: what the calibrated laws pull to)")

    soc_trips = sorted({r.trip for r in runs if r.trace})
    fig, axes = plt.subplots(max(1, len(soc_trips)), 1, figsize=(11, 1.0 + 3.0 * max(1, len(soc_trips))), squeeze=False)
    for ax, trip in zip(axes[:, 0], soc_trips):
        for strategy in TABLE_ORDER:
            for run in (r for r in runs if r.strategy == strategy and r.trip == trip and r.trace):
                colour, style, width = SOC_STYLES.get(strategy, ('C9', '-', 0.9))
                ax.plot(run.trace['position_km'], run.trace['soc'], color=colour, ls=style, lw=width, alpha=0.85,
                        label=STRATEGY_LABELS[strategy])
        ax.set_title(f'{trip}: simulated SoC per strategy', fontsize=9)
        ax.set_ylabel('SoC')
    axes[-1, 0].set_xlabel('distance [km]')
    finish(fig, axes[0, 0], out_dir / 'fig_soc.png', 7)       # the legend on the first panel
    plot_ledger(out_dir, runs, finish, plt)


def plot_ledger(out_dir, runs, finish, plt):
    """fig_ledger.png: one stacked bar per strategy, the fuel by what the engine did (kg)
    and beside it the drivetrain's losses (MJ), summed over the trips every ledgered row has."""
    strategies = [s for s in TABLE_ORDER if any(r.strategy == s and r.ledger is not None for r in runs)]
    trips = sorted(set.intersection(*[{r.trip for r in runs if r.strategy == s and r.ledger is not None}
                                      for s in strategies])) if strategies else []
    totals = [(s, ledger_totals(runs, s, trips)) for s in strategies]
    totals = [(s, t) for s, t in totals if t is not None]
    if not totals:
        return
    fig, (fuel_ax, loss_ax) = plt.subplots(1, 2, figsize=(13, 5))
    labels = [STRATEGY_LABELS.get(s, s) for s, _ in totals]
    positions = np.arange(len(totals))
    for ax, parts, scale in ((fuel_ax, [(h, (n,)) for h, n in FUEL_MODES], FUEL_LHV_J_PER_KG), (loss_ax, LOSSES, 1e6)):
        bottom = np.zeros(len(totals))
        for heading, names in parts:
            values = np.array([sum(getattr(t, name) for name in names) / scale for _, t in totals])
            ax.barh(positions, values, left=bottom, label=heading)
            bottom += values
        ax.set_yticks(positions, labels if ax is fuel_ax else [''] * len(labels), fontsize=7)
        ax.invert_yaxis()
    loss_ax.set(xlabel='MJ', title='drivetrain losses')
    loss_ax.legend(fontsize=7)
    finish(fig, fuel_ax, out_dir / 'fig_ledger.png', 7, xlabel='fuel kg',
           title=f"where the fuel went ({len(trips)} trips)")
