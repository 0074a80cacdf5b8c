"""The paper's own figures: what is stored, where it is stated, and the report beside ours."""

import math

import pytest

from reff_policy.benchmark import (
    beside_the_paper, overview_table, paper_cell, paper_row, runtime_medians, runtime_ratios,
    runtime_table)
from reff_policy.paper_figures import (
    METHODS, METRICS, NOTES, notes_of, paper_figure, PaperFigure, PLOT_ONLY, PLOTTED,
    stated_figures, TABLE4, TABLE5, TASK_METRICS, TASKS)


def summary(**changes: object) -> dict:
    """Return a hand-made entry of a task's results, as ``reff_benchmark`` builds it."""
    entry = {
        'episodes': 400, 'success_rate': 99.5, 'timesteps_median': 91.0, 'timesteps_p25': 71.0,
        'timesteps_p75': 116.0, 'normalised_reward_median': 0.02527,
        'normalised_reward_p25': 0.02073, 'normalised_reward_p75': 0.03038,
        'goal_visibility': 100.0, 'goal_visibility_random': 98.7,
        'spearman_value_vs_minus_reff': 0.417, 'checkpoints': 2,
        'loss_plateau': ['not reached', 959]}
    entry.update(changes)
    return entry


# Spot checks against the paper's text and tables, each quoting where the number stands.


def test_success_rates_quoted_in_section_5_1():
    # "at Navigation-level-2, our approach achieves a success rate of 55.5%, ... over the
    # strongest baseline (GCPO at 38.7%)"
    assert paper_figure('navigation2', 'reff', 'success_rate').value == 55.5
    assert paper_figure('navigation2', 'gcpo', 'success_rate').value == 38.7
    # "At Building-level-2, our method reaches 88.4%, improving over GCPO by 32.7 points and
    # more than double the performance of SRL-Std (38.8%)": GCPO's own 55.7 is 88.4 - 32.7.
    assert paper_figure('building2', 'reff', 'success_rate').value == 88.4
    gcpo = paper_figure('building2', 'gcpo', 'success_rate')
    assert gcpo.value == pytest.approx(88.4 - 32.7) and '32.7' in gcpo.source
    assert paper_figure('building2', 'srl_std', 'success_rate').value == 38.8
    # "Navigation-level-1 and Building-level-1, our method improves success rates to 99.6%
    # and 99.2%"
    assert paper_figure('navigation1', 'reff', 'success_rate').value == 99.6
    assert paper_figure('building1', 'reff', 'success_rate').value == 99.2
    # Table 7, sparse row: "Fading-level-2 Sparse 61.10%"
    fading = paper_figure('fading2', 'reff', 'success_rate')
    assert fading.value == 61.1 and fading.source == 'Table 7, sparse row'


def test_timesteps_and_rewards_quoted_in_section_5_1_and_tables_6_7():
    # Table 7: "Navigation-level-2 Sparse ... 242 (97 ; 1000)"; section 5.1: "the 25th
    # percentile of GCPO which is at 258", "almost half of GCPO (467)"
    reff = paper_figure('navigation2', 'reff', 'timesteps_median')
    assert (reff.value, reff.p25, reff.p75) == (242, 97, 1000)
    gcpo = paper_figure('navigation2', 'gcpo', 'timesteps_median')
    assert (gcpo.value, gcpo.p25, gcpo.p75) == (467, 258, None)
    # "In Building-level-1, our approach achieves a median of 77 steps, compared to GCPO's 124
    # and MEGA's 156, with our 75th percentile (116.25)"
    building = paper_figure('building1', 'reff', 'timesteps_median')
    assert (building.value, building.p25, building.p75) == (77, None, 116.25)
    assert paper_figure('building1', 'mega', 'timesteps_median').value == 156
    # "our 25th percentile (85) substantially earlier than GCPO's 315": no GCPO median.
    fading = paper_figure('fading2', 'gcpo', 'timesteps_median')
    assert fading.value is None and fading.p25 == 315 and fading.given
    # Table 7: "Building-level-2 Sparse 88.40% 0.01339 (0.00994 ; 0.01679)"
    reward = paper_figure('building2', 'reff', 'normalised_reward_median')
    assert (reward.value, reward.p25, reward.p75) == (0.01339, 0.00994, 0.01679)
    # "our 25th percentile (-0.0017) is better than the median of PPO+Ent (-0.0018)"
    assert paper_figure('navigation2', 'ppo_ent', 'normalised_reward_median').value == -0.0018


def test_tables_4_and_5_and_section_5_2_and_a11():
    # Table 5: "Navigation-level-1 48.61% 99.35%"
    assert paper_figure('navigation1', 'reff', 'goal_visibility').value == 99.35
    assert paper_figure('navigation1', 'reff', 'goal_visibility_random').value == 48.61
    # Table 4: "Fading-level-1 1928 7047 0.2736"
    assert paper_figure('fading1', 'reff', 'rint_negative_closer_ratio').value == 0.2736
    # Table 4 prints "Building-level-2" twice; the first of them stands where level 1 would.
    assert 'level 1 by its place' in paper_figure(
        'building1', 'reff', 'rint_negative_closer_ratio').source
    # "over Building-level-0 PPO has plateau at 1636 whereas ours at 576 thus the ratio of 0.35
    # whereas the corresponding correlation value of 2 - 2 rho = 0.38"
    assert paper_figure('building0', 'ppo', 'loss_plateau').value == 1636
    assert paper_figure('building0', 'reff', 'loss_plateau').value == 576
    assert paper_figure('building0', 'reff', 'plateau_ratio_to_ppo').value == 0.35
    assert paper_figure('building0', 'reff', 'two_minus_two_rho').value == 0.38
    # A.11: "between 1.2 - 1.25 on navigation environment, ... between 1.1 - 1.17 on a more
    # complex building environment ... SRL-Std to PPO at 1.29 - 1.51 on navigation"
    navigation = paper_figure('navigation0', 'reff', 'runtime_ratio')
    assert (navigation.value, navigation.low, navigation.high) == (None, 1.2, 1.25)
    assert (paper_figure('building2', 'reff', 'runtime_ratio').low,
            paper_figure('building2', 'reff', 'runtime_ratio').high) == (1.1, 1.17)
    assert paper_figure('navigation2', 'srl_std', 'runtime_ratio').high == 1.51


def test_table_4_ratios_are_its_counts():
    # To the last printed digit: 3132 / 16008 = 0.19565 is printed 0.1956.
    for task, (negative, total, ratio) in TABLE4.items():
        assert negative / total == pytest.approx(ratio, abs=1e-4), task


# What the paper only plots, and what it does not have.


def test_a_plotted_figure_without_a_number_is_not_given_and_says_plot_only():
    figure = paper_figure('fading1', 'reff', 'success_rate')
    assert figure == PaperFigure(value=None, source=f'Figure 2 ({PLOT_ONLY})')
    assert not figure.given
    assert paper_figure('navigation0', 'aim', 'loss_plateau').source == 'Figure 5 (plot only)'
    assert paper_figure('fading2', 'ngu', 'runtime_ratio').source.endswith('(plot only)')
    assert not paper_figure('navigation1', 'reff', 'spearman_value_vs_minus_reff').given


def test_what_the_paper_has_not_is_none():
    assert paper_figure('navigation1', 'ppo', 'goal_visibility') is None  # Table 5: reff only
    assert paper_figure('navigation1', 'gcpo', 'rint_negative_closer_ratio') is None
    assert paper_figure('navigation1', 'reff', 'dense_success_rate') is None  # levels 0, 2
    assert paper_figure('navigation1', 'a_new_method', 'success_rate') is None
    assert paper_figure('navigation3', 'reff', 'success_rate') is None
    with pytest.raises(ValueError, match='unknown metric'):
        paper_figure('navigation1', 'reff', 'succes_rate')


def test_a_task_metric_is_the_same_for_every_method():
    assert {paper_figure('fading2', m, 'goal_visibility_random').value for m in METHODS} == {
        86.90}


def test_every_stored_figure_has_a_source_and_a_sane_value():
    stored = stated_figures()
    assert len(stored) > 80
    for (task, method, metric), figure in stored.items():
        where = (task, method, metric)
        assert task in TASKS and metric in METRICS, where
        assert (method == '') == (metric in TASK_METRICS) and method in METHODS + ('',), where
        assert figure.source.strip() and PLOT_ONLY not in figure.source, where
        assert figure.given, where
        numbers = [x for x in (figure.value, figure.p25, figure.p75, figure.low, figure.high)
                   if x is not None]
        assert all(math.isfinite(x) for x in numbers), where
        if figure.p25 is not None and figure.p75 is not None:
            assert figure.p25 <= figure.p75, where
        for quartile, sign in ((figure.p25, 1), (figure.p75, -1)):
            if quartile is not None and figure.value is not None:
                assert sign * (figure.value - quartile) >= 0, where
        if metric.endswith('success_rate') or metric.startswith('goal_visibility'):
            assert all(0 <= x <= 100 for x in numbers), where
        elif metric.endswith('timesteps_median'):
            assert all(1 <= x <= 1000 for x in numbers), where
        elif metric.endswith('normalised_reward_median'):
            assert all(-0.1 < x < 0.1 for x in numbers), where
        elif metric in ('rint_negative_closer_ratio', 'plateau_ratio_to_ppo',
                        'two_minus_two_rho'):
            assert all(0 < x < 1 for x in numbers), where
        elif metric == 'loss_plateau':
            assert all(x == int(x) and x > 0 for x in numbers), where
        elif metric == 'runtime_ratio':
            assert all(1 <= x < 2 for x in numbers), where
            assert (figure.low is None) == (figure.high is None), where
            assert figure.low is None or figure.low < figure.high, where
        else:
            pytest.fail(f'no range check for {where}')
    # Table 5 covers all nine tasks; trained policies see the goal more than random ones.
    assert set(TABLE5) == set(TASKS) == set(TABLE4)
    assert all(random < trained for random, trained in TABLE5.values())


def test_the_plots_and_the_notes_name_real_tasks_metrics_and_sources():
    assert set(PLOTTED) <= set(METRICS)
    for note in NOTES:
        assert note.tasks and set(note.tasks) <= set(TASKS) and note.source.strip()
        assert note.values and all(math.isfinite(v) for v in note.values)
    # "compared to the best baseline scores of 84.0% and 86.4%": no method is named.
    assert [n.values for n in notes_of('navigation1') if n.metric == 'success_rate'] == [
        (84.0,)]


# The report's section beside the paper.


def test_paper_cells():
    assert paper_cell(None) == 'not given'
    assert paper_cell(PaperFigure(value=None, source='Figure 4 (plot only)')) == \
        'not given (plot only)'
    assert paper_cell(PaperFigure(value=242, p25=97, p75=1000, source='t')) == '242 (97; 1000)'
    assert paper_cell(PaperFigure(value=77, p75=116.25, source='t')) == '77 (p75 116.25)'
    assert paper_cell(PaperFigure(value=None, p25=315, source='t')) == 'not given (p25 315)'
    assert paper_cell(PaperFigure(value=0.00702, p25=0.00004, p75=0.01, source='t')) == \
        '0.00702 (0.00004; 0.01)'
    assert paper_cell(PaperFigure(value=None, low=1.2, high=1.25, source='t'), 'x') == \
        '1.2-1.25x'


def test_rows_beside_the_paper_hold_ours_the_papers_and_the_differences():
    reff = paper_row('navigation1', 'reff', summary(), 0.99)
    assert reff == ['99.5', '99.6', '-0.1',
                    '91 (71; 116)', '87', '+4',
                    '0.02527 (0.02073; 0.03038)', '0.0249 (p25 0.0201)', '+0.00037',
                    '100.0', '99.35', '+0.7',
                    'not reached, 959', 'not given (plot only)', '-',
                    '0.99x', '1.2-1.25x', '0.21x below']
    ppo = paper_row('building0', 'ppo', summary(loss_plateau=[1500, 1700, 1650]), 1.0)
    assert ppo[9:] == ['100.0', 'not given', '-', '1500, 1700, 1650', '1636', '+14',
                       '1.00x', '1x', '+0.00x']
    assert ppo[:3] == ['99.5', 'not given (plot only)', '-']
    gcpo = paper_row('fading2', 'gcpo', summary(timesteps_median=1000.0), None)
    assert gcpo[3:6] == ['1000 (71; 116)', 'not given (p25 315)', '-']
    assert gcpo[-3:] == ['-', 'not given (plot only)', '-']
    assert paper_row('building1', 'reff', summary(), 1.3)[-3:] == ['1.30x', '1.1-1.17x',
                                                                   '0.13x above']
    assert paper_row('fading1', 'reff', summary(), 1.2)[-1] == 'within'


def test_the_section_lists_every_method_and_names_the_sources():
    results = {'ppo': summary(spearman_value_vs_minus_reff=0.5, loss_plateau=[1000, 1000]),
               'reff': summary(spearman_value_vs_minus_reff=0.75, loss_plateau=[400, 400])}
    section = beside_the_paper('building0', results, {'ppo': 1.0, 'reff': 1.1})
    lines = section.splitlines()
    assert lines[0] == '### Beside the paper'
    assert lines[2].startswith('| method | success %: ours | success %: paper | '
                               'success %: difference | median steps: ours |')
    assert lines[2].count('|') == lines[3].count('|') == 20
    assert lines[4].startswith('| ppo | 99.5 | not given (plot only) | - | ')
    assert lines[5] == ('| reff | 99.5 | 99.6 | -0.1 | 91 (71; 116) | 60 (48; 78) | +31 | '
                        '0.02527 (0.02073; 0.03038) | 0.02833 (0.02533; 0.0325) | -0.00306 | '
                        '100.0 | 99.48 | +0.5 | 400, 400 | 576 | -176 | 1.10x | 1.1-1.17x | '
                        'within |')
    assert ('reff success %, reff median steps, reff median normalised reward from '
            'Table 6, sparse row') in section
    assert 'ppo plateau update, reff plateau update from section 5.2 text' in section
    assert 'Shown only as plots, with no number stated: Figure 2, Figure 4, Figure 3.' in section
    assert ("A randomly initialised policy's goal visibility: ours 98.7%, the paper 85.33% "
            '[Table 5, randomly initialised policy] (difference +13.4).') in section
    assert 'the paper 0.0928 [Table 4: 627 of 6755 steps]' in section
    # Section 5.2's two figures with ours beside them: 400 / 1000 and 2 - 2 x 0.75.
    assert "reff plateau update over ppo's 0.35, ours 0.40 [section 5.2 text: 576 / 1636]" \
        in section
    assert 'reff 2 - 2 rho 0.38, ours 0.50 [section 5.2 text]' in section
    assert 'GCPO / PPO runtime ratio 1.38-1.62 (environments not named) [A.11 text]' in section


def test_a_grid_without_ppo_or_random_visibility_still_reports():
    results = {'reff': summary(goal_visibility_random=float('nan'))}
    section = beside_the_paper('navigation2', results, runtime_ratios({'reff': (2.0, 0.1)}))
    assert '| reff | 99.5 | 55.5 | +44.0 |' in section
    assert '| - | 1.2-1.25x | - |' in section
    assert 'goal visibility: ours not measured, the paper 56.39%' in section


def test_runtime_table_reads_the_same_from_its_medians(tmp_path):
    for method, seconds in (('ppo', (9.0, 2.0, 2.0, 2.2)), ('reff', (9.0, 2.4, 2.5, 2.6))):
        folder = tmp_path / f'navigation1__{method}__1'
        folder.mkdir()
        rows = ['global_step,seconds_per_update,bonus_seconds'] + [
            f'{k},{s},0.1' for k, s in enumerate(seconds)]
        (folder / 'metrics.csv').write_text('\n'.join(rows) + '\n')
    seeds = {'ppo': [1], 'reff': [1]}
    medians = runtime_medians('navigation1', ['ppo', 'reff'], seeds, tmp_path)
    assert medians == {'ppo': (2.0, 0.1), 'reff': (2.5, 0.1)}  # the first update left out
    assert runtime_ratios(medians) == {'ppo': 1.0, 'reff': 1.25}
    table = runtime_table('navigation1', ['ppo', 'reff'], seeds, tmp_path)
    assert table == ('| method | s per iteration | in its module | / ppo |\n|---|---|---|---|\n'
                     '| ppo | 2.00 | 0.10 | 1.00x |\n| reff | 2.50 | 0.10 | 1.25x |\n')
    assert runtime_table('navigation1', ['ppo', 'reff'], seeds, tmp_path, medians) == table


def test_runtimes_compare_only_runs_trained_on_one_machine(tmp_path):
    from reff_policy.actor_critic import ActorCritic
    from reff_policy.benchmark import same_machine_seeds
    from reff_policy.checkpoint import ObservationLayout, save_checkpoint

    layout = ObservationLayout(task='navigation', categories=('goal',), num_bins=4, level=1)
    machines = {('ppo', 1): ['a'], ('ppo', 2): ['b'], ('ppo', 3): None, ('reff', 1): ['b'],
                ('reff', 2): ['a', 'b'], ('reff', 3): ['b'], ('reff', 4): ['c'],
                ('reff', 5): ['c'], ('reff', 6): ['c'], ('reff', 7): None}
    for (method, seed), trained in machines.items():
        folder = tmp_path / f'navigation1__{method}__{seed}'
        folder.mkdir()
        extra = {} if trained is None else {'machines': trained}
        save_checkpoint(folder / 'final.pt', ActorCritic(layout.size, 2, hidden=4), layout, extra)
    seeds = {'ppo': [1, 2, 3], 'reff': [1, 2, 3, 4, 5, 6, 7]}
    kept, note = same_machine_seeds('navigation1', ['ppo', 'reff'], seeds, tmp_path)
    # c trained the most runs but no ppo to divide by; b has ppo and reff, a ppo alone.
    assert kept == {'ppo': [2], 'reff': [1, 3]}
    assert note == ('3 of 10 runs, those trained on one machine (boot b); left out: ppo seed 1 '
                    '(another machine), ppo seed 3 (machine not recorded), reff seed 2 (trained '
                    'on several machines), reff seed 4 (another machine), reff seed 5 (another '
                    'machine), reff seed 6 (another machine), reff seed 7 (machine not '
                    'recorded)')
    # Where no run has a machine, none is compared: a grid's runs come from several sessions.
    assert same_machine_seeds('navigation1', ['ppo', 'reff'], {'ppo': [3], 'reff': [2, 7]},
                              tmp_path) == (
        {'ppo': [], 'reff': []}, 'no run with its machine recorded (runs from before they were '
        'kept), so none is compared')
    assert same_machine_seeds('navigation1', ['reff'], {'reff': [2]}, tmp_path) == (
        {'reff': []}, 'every run trained on several machines, so none is compared')
    # One machine's runs alone: nothing to say.
    assert same_machine_seeds('navigation1', ['reff'], {'reff': [4, 5]}, tmp_path) == (
        {'reff': [4, 5]}, '')


def test_table_4s_ratio_stands_beside_the_papers_when_measured():
    measured = beside_the_paper('fading1', {'reff': summary(rint_negative_closer_ratio=0.4)},
                                {})
    assert ('the paper 0.2736 [Table 4: 1928 of 7047 steps]; ours 0.4000 (difference '
            '+0.1264,') in measured
    older = beside_the_paper('fading1', {'reff': summary()}, {})
    assert 'ours not measured (the evaluations predate the count' in older


def test_the_overview_has_a_row_per_task_and_method_with_the_papers_figures():
    table = overview_table({'navigation2': {'ppo': summary(), 'reff': summary()},
                            'building0': {'reff': summary(success_rate=90.0)},
                            'fading2': {'gcpo': summary()}})
    lines = table.splitlines()
    assert len(lines) == 2 + 4
    assert lines[2].startswith('| navigation2 | ppo | 99.5 | - | 91 (71; 116) | - |')
    assert lines[3].startswith('| navigation2 | reff | 99.5 | 55.5 | 91 (71; 116) |')
    assert lines[4].startswith('| building0 | reff | 90.0 | ')
    # The paper states only a quartile of GCPO's fading2 steps: no median to set beside ours.
    assert lines[5].startswith('| fading2 | gcpo | 99.5 | - | 91 (71; 116) | - |')


def test_figures_2_to_4_have_a_panel_per_family_in_the_papers_order(tmp_path):
    import matplotlib.image

    from reff_policy.evaluate import family_bars, family_figures

    summaries = {f'{family}{level}': {'ppo': summary(), 'reff': summary(
        timesteps_median=100.0 + level)}
        for family in ('fading', 'navigation') for level in (2, 0)}
    bars = family_bars(summaries, 'timesteps_median', 'timesteps_p25', 'timesteps_p75')
    assert list(bars) == ['navigation', 'fading']
    # (level, median, down to p25, up to p75), levels ascending.
    assert bars['fading']['reff'] == [(0, 100.0, 29.0, 16.0), (2, 102.0, 31.0, 14.0)]
    assert bars['navigation']['ppo'] == [(0, 91.0, 20.0, 25.0), (2, 91.0, 20.0, 25.0)]
    assert family_bars(summaries, 'success_rate', None, None)['fading']['ppo'][0] == (
        0, 99.5, 0.0, 0.0)
    # Each seed's figure, where kept per seed, is a dot on its method's bar.
    from reff_policy.evaluate import seed_points

    summaries['navigation2']['reff']['per_seed'] = {
        '1': {'success_rate': 90.0, 'timesteps_median': 80.0},
        '2': {'success_rate': 30.0, 'timesteps_median': 1000.0}}
    assert seed_points(summaries, 'success_rate') == {'navigation': {'reff': [(2, [90.0, 30.0])]}}
    assert seed_points(summaries, 'normalised_reward_median') == {}
    # The paper's stated figure, where it states one: reff's success (section 5.1, Tables
    # 6-7); PPO's bars it only plots.
    from reff_policy.evaluate import paper_points

    assert paper_points(summaries, 'success_rate') == {
        'navigation': {'reff': [(2, 55.5), (0, 99.9)]}, 'fading': {'reff': [(2, 61.1), (0, 99.9)]}}
    paths = family_figures(summaries, tmp_path)
    assert [p.name for p in paths] == ['figure2_success.png', 'figure3_normalised_reward.png',
                                       'figure4_timesteps.png']
    # Two panels of 4 x 3.2 inches at 120 dpi.
    assert matplotlib.image.imread(paths[0]).shape[:2] == (384, 960)


def test_a_tuning_outcome_gives_each_finished_methods_value(tmp_path):
    import json

    from reff_policy.benchmark import main, tuned_method_args

    best = tmp_path / 'best.json'
    best.write_text(json.dumps({
        'method_args': ['ppo_ent=--entropy-coefficient 0.01', 'reff=--alpha 2.5'],
        'incomplete': ['ppo', 'srl_std__srl_eta0_0.001', 'aim__aim_weight_1']}))
    # Plain ppo has nothing to choose, trained or not.
    assert tuned_method_args(best, ['ppo', 'reff']) == ['reff=--alpha 2.5']
    with pytest.raises(ValueError, match='the tuning of aim, srl_std has points'):
        tuned_method_args(best, ['reff', 'srl_std', 'aim'])
    # A method the outcome never tuned (a reff_tune of other methods wrote it) has no value.
    with pytest.raises(ValueError, match='no value for gcpo, ngu'):
        tuned_method_args(best, ['ppo', 'reff', 'ngu', 'gcpo'])
    (tmp_path / 'other.json').write_text('{"task": "navigation1"}')
    with pytest.raises(ValueError, match='not a reff_tune best.json'):
        tuned_method_args(tmp_path / 'other.json', ['reff'])
    # The grid refuses before training anything, and its report says what each method got.
    with pytest.raises(SystemExit):
        main(['--tuned', str(best), '--methods', 'aim', '--no-train',
              '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'out')])
    assert main(['--tuned', str(best), '--methods', 'reff', '--tasks', 'fading0', '--no-train',
                 '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'out')]) == 0
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert f'Options: reff --alpha 2.5 (values from {best}).' in report
    assert 'No run of this task has finished.' in report
