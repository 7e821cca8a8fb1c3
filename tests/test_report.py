"""The comparison cannot flatter: fuel charge-balanced to x_f, runs that miss x_f and trips
not complete for every strategy left out of the table (and listed), per-trip spread."""

import pytest

from phev_comparison.report import report
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_L, FUEL_DENSITY_KG_PER_L
from test_hostile_files import tiny_run_bag


def report_of(out, runs):
    """The report of run bags made from {trip: {strategy: (final SoC, fuel kg)}}, lambda0 -4.7, x_f 0.30."""
    for trip, strategies in runs.items():
        for strategy, (soc, fuel) in strategies.items():
            tiny_run_bag(out / 'runs' / f'{trip}_{strategy}', 'route', f'{trip}_{strategy}', trip=trip,
                         final_soc=soc, fuel_kg=fuel, lambda0=-4.7, final_soc_target=0.30)
    return report(out)


def test_fuel_is_balanced_to_x_f_and_a_run_below_x_f_leaves_its_trip_out(tmp_path):
    out = tmp_path / 'out'
    runs = {   # trip: {strategy: (final SoC, fuel kg)}
        'trip_a': {'cdcs': (0.300, 1.000), 'soc_ref_detailed': (0.310, 0.950), 'cost_to_go': (0.297, 0.960)},
        'trip_b': {'cdcs': (0.302, 1.100), 'soc_ref_detailed': (0.300, 1.040), 'cost_to_go': (0.280, 0.900)},
    }
    text, figures, table = report_of(out, runs)
    # by hand: 4.7 EUR per unit SoC at 1.75 EUR/l and 0.745 kg/l is 4.7 / 2.349 = 2.0009 kg per unit SoC
    kg_per_soc = 4.7 / (FUEL_PRICE_EUR_PER_L / FUEL_DENSITY_KG_PER_L)
    corrected = {f.name: f.fuel_corrected_kg for f in figures}
    assert corrected['trip_a_soc_ref_detailed'] == pytest.approx(0.950 - 0.010 * kg_per_soc, abs=1e-9)
    assert corrected['trip_a_cost_to_go'] == pytest.approx(0.960 + 0.003 * kg_per_soc, abs=1e-9)
    # trip_b's cost-to-go run ends 0.02 below x_f: the whole trip leaves the table, listed with why
    assert all(row['runs'] == 1 for row in table.values())
    assert 'trip_b: cost_to_go ends at SoC 0.280, below x_f = 0.30' in text
    assert table['soc_ref_detailed']['fuel_corrected_kg'] == pytest.approx(0.950 - 0.010 * kg_per_soc)
    expected = ((0.950 - 0.010 * kg_per_soc) - 1.000) / 1.000 * 100
    assert f'{expected:+.1f} %' in text.splitlines()[4]           # the SoC-ref row, on corrected fuel


def test_a_strategy_below_x_f_on_every_trip_is_flagged_and_takes_no_trip_out(tmp_path):
    out = tmp_path / 'out'
    runs = {   # trip: {strategy: (final SoC, fuel kg)}; cost_to_go misses x_f on both trips
        'trip_a': {'cdcs': (0.300, 1.000), 'soc_ref_detailed': (0.300, 0.950), 'cost_to_go': (0.290, 0.930)},
        'trip_b': {'cdcs': (0.300, 1.100), 'soc_ref_detailed': (0.301, 1.040), 'cost_to_go': (0.288, 1.000)},
    }
    text, figures, table = report_of(out, runs)
    kg_per_soc = 4.7 / (FUEL_PRICE_EUR_PER_L / FUEL_DENSITY_KG_PER_L)
    assert all(row['runs'] == 2 for row in table.values())          # both trips stay in the table
    # its deficit is charged at the plan's marginal cost: 0.010 and 0.012 of SoC
    assert table['cost_to_go']['fuel_corrected_kg'] == pytest.approx(0.930 + 1.000 + 0.022 * kg_per_soc)
    row = next(line for line in text.splitlines() if line.startswith('| DP cost-to-go'))
    assert '(MISSES x_f on every trip)' in row
    assert 'MISSES x_f ON EVERY TRIP' in text and '0.290, 0.288' in text and 'LEFT OUT' not in text


def test_the_targets_compare_each_cost_to_go_law_with_the_soc_reference_law_of_its_kind(tmp_path):
    out = tmp_path / 'out'
    runs = {'trip_a': {'cdcs': (0.300, 1.000), 'soc_ref_detailed': (0.300, 0.990), 'cost_to_go': (0.300, 0.995),
                       'soc_ref_detailed_cal': (0.300, 0.900), 'cost_to_go_cal': (0.300, 0.915)}}
    text, _, _ = report_of(out, runs)      # every run ends on x_f: no charge correction
    # by hand: 0.995 / 0.990 - 1 = +0.51 %, 0.915 / 0.900 - 1 = +1.67 %, 0.17 points beyond 1.5 %
    assert '- DP cost-to-go vs SoC-ref detailed: +0.51 % fuel at x_f (met; target within 1.5 %)' in text
    assert ('- DP cost-to-go, calibrated vs SoC-ref detailed, calibrated: +1.67 % fuel at x_f '
            '(MISSED by 0.17 points; target within 1.5 %)') in text


def test_a_share_that_misses_by_less_than_a_point_says_by_how_much():
    from phev_comparison.report import share_verdict

    assert share_verdict(79.6, 80) == '79.6 % (MISSED by 0.4 points)'       # not '80 % (MISSED by 0 points)'
    assert share_verdict(84.2, 80) == '84 % (met)' and share_verdict(80.0, 80) == '80 % (met)'
    assert share_verdict(float('nan'), 80) == '-'


def test_the_results_page_sets_the_paper_s_table_3_beside_ours():
    """tools/results.py's Table 3 rows: ours from the report's table, the paper's as published
    (Table 3: SoC-ref detailed 209 Ah, 5.45 kg; CDCS 241 Ah, 5.85 kg), each change against
    CDCS by hand: (5.45 - 5.85) / 5.85 = -6.8 %, (209 - 241) / 241 = -13.3 %; ours
    (2.79 - 3.00) / 3.00 = -7.0 %, (135 - 150) / 150 = -10.0 %."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location('results_tool', Path(__file__).resolve().parents[1] / 'tools' /
                                                  'results.py')
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    row = {'fuel_kg': 2.80, 'fuel_corrected_kg': 2.79, 'ah_throughput': 135.0, 'final_soc': 0.301, 'c_rate': 1.40}
    cdcs = {'fuel_kg': 3.01, 'fuel_corrected_kg': 3.00, 'ah_throughput': 150.0, 'final_soc': 0.300, 'c_rate': 1.55}
    lines = tool.table3_lines({'soc_ref_detailed_cal': row, 'cdcs': cdcs}, 4)
    detailed = next(line for line in lines if line.startswith('| SoC-ref detailed, calibrated |'))
    assert detailed == ('| SoC-ref detailed, calibrated | 135 / 209 | 2.80 / 5.45 | 0.301 / 0.295 | 1.40 / 1.49 '
                        '| -7.0 % / -6.8 % | -10.0 % / -13.3 % |')
    assert any(line.startswith('| CDCS | 150 / 241 | 3.01 / 5.85 |') for line in lines)
    assert not any(line.startswith('| SoC-ref simplified') for line in lines)       # rows only where ours ran
    assert tool.table3_lines({'soc_ref_detailed': row}, 4) == []                     # no CDCS, no table


def test_engine_use_is_measured_in_the_bound_s_stages_on_the_cdcs_run_s_demand():
    import numpy as np

    from phev_comparison.report.reading import RunFigures, stage_means
    from phev_comparison.report.summary import engine_use

    # 100 Hz for 3 s, the engine on from 1.0 s to 1.6 s: 60 of stage 1's 100 steps, so stage 1 counts as on
    time_s = np.arange(300) * 0.01
    assert list(stage_means(time_s, (time_s >= 1.0) & (time_s < 1.6)) > 0.5) == [False, True, False]
    assert stage_means(time_s, time_s)[2] == pytest.approx(2.495)

    stages = lambda *on: np.isin(np.arange(10), on)
    demand = np.arange(10) * 100.0                                  # N m in stages 0..9
    runs = [RunFigures('a_cdcs', 'cdcs', 'a', True, engine_stages=stages(2, 3), demand_stages=demand),
            RunFigures('a_soc_ref_detailed', 'soc_ref_detailed', 'a', True, engine_stages=stages(3, 4, 5),
                       demand_stages=np.full(10, 9999.0)),          # its own demand is not the one used
            RunFigures('a_hindsight_bound', 'hindsight_bound', 'a', True, engine_stages=stages(4, 5, 6, 7))]
    use = engine_use(runs, 'soc_ref_detailed', ['a'])
    # by hand: on in 3 of 10 s; CDCS's demand there (300 + 400 + 500) / 3; on in stages 4 and 5 of the
    # bound's 4, 5, 6, 7 (2 of 4); of its own 3, stage 3 with the bound off (1 of 3)
    assert use['on_share'] == pytest.approx(30.0) and use['demand_while_on_nm'] == pytest.approx(400.0)
    assert use['bound_on_share'] == pytest.approx(50.0) and use['own_on_bound_off'] == pytest.approx(100 / 3)
    bound = engine_use(runs, 'hindsight_bound', ['a'])
    assert bound['on_share'] == pytest.approx(40.0) and bound['demand_while_on_nm'] == pytest.approx(550.0)
    assert engine_use(runs, 'cost_to_go', ['a']) is None            # no run of it
    assert engine_use(runs, 'soc_ref_detailed', ['a', 'b']) is None  # not on every trip
