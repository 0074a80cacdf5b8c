"""Offline evaluation of bags: the sample stack run, re-scoring, a real robot's bag, damage."""

import json
import math
import shutil

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from conftest import REPO
from reff_bags import bag_evaluation
from reff_bags.bag_metrics import bands, evaluate_bag
from reff_bags.bag_report import write_report
from reff_reward.reward_settings import RewardSettings

SAMPLE_BAG = REPO / 'bags' / 'sample_navigation1'


def recorded_steps(bag):
    """Return the step records and reff/reward r_int of a bag by episode (read with rosbags)."""
    records, r_int = {}, {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic not in ('/reff/step', '/reff/reward'):
                continue
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            if connection.topic == '/reff/step':
                records[stamp] = {v.key: v.value for v in message.status[0].values}
            else:
                r_int[stamp] = message.vector.y
    episodes = {}
    for stamp in sorted(records):
        record = records[stamp]
        episodes.setdefault(int(record['episode']), []).append(
            (float(record['goal_distance']), r_int[stamp], record['goal_visible'] == 'True'))
    return episodes


def test_sample_bag_episodes_and_protocol_figures(tmp_path):
    report, series = evaluate_bag(SAMPLE_BAG)
    assert report.source == 'stack' and report.values == 'recorded'
    # docs/bags.md's sample: two complete episodes of 95 and 69 steps, and the 7 steps of a
    # third that the recording stopped in.
    assert [(e.episode, e.steps, e.complete, e.success) for e in report.episodes] == [
        (0, 95, True, True), (1, 69, True, True), (2, 7, False, False)]
    assert report.overall['success_percent'] == 100.0
    # Timesteps over the complete episodes, numpy's linear percentiles of 69 and 95.
    assert report.overall['timesteps'] == {'median': 82.0, 'p25': 75.5, 'p75': 88.5}
    assert report.overall['steps'] == 95 + 69 + 7
    # Table 4 counted independently from the records and rewards (read with rosbags): a
    # step t >= 1 where r_int < 0 although the goal distance fell from t - 1.
    episodes = recorded_steps(SAMPLE_BAG)
    assert [len(steps) for steps in episodes.values()] == [96, 70, 8]  # with each start
    negative_closer = [sum(1 for (before, _, _), (after, r_int, _) in zip(steps, steps[1:])
                           if after < before and r_int < 0) for steps in episodes.values()]
    assert negative_closer == [e.negative_r_int_closer for e in report.episodes] == [40, 31, 3]
    assert report.overall['negative_r_int_closer'] == 74
    assert report.overall['negative_r_int_closer_ratio'] == 74 / 171
    # Every record of the sample says the goal is visible: 100%, per episode and overall.
    assert all(seen for steps in episodes.values() for _, _, seen in steps)
    assert [e.goal_visible_percent for e in report.episodes] == [100.0, 100.0, 100.0]
    assert report.overall['goal_visible_percent'] == 100.0
    for summary, values in zip(report.episodes, series):
        assert values['cumulative_r_int'].size == summary.steps
        assert np.isfinite(values['cumulative_r_int']).all()
        # While the goal stays visible, r_int telescopes: its sum is R_eff(0) - R_eff(T).
        if summary.complete and summary.goal_visible_percent == 100.0:
            r_eff = values['r_eff']
            assert math.isclose(values['cumulative_r_int'][-1], r_eff[0] - r_eff[-1],
                                abs_tol=1e-9)
    written = write_report(report, series, tmp_path)
    assert {p.name for p in written} >= {'report.json', 'report.md', 'cumulative_r_int.png',
                                         'kappa_change.png', 'r_eff.png', 'trajectories.png'}
    document = json.loads((tmp_path / 'report.json').read_text())
    assert document['overall']['complete_episodes'] == 2
    assert '| episodes (complete) |' in (tmp_path / 'report.md').read_text()


def test_rescoring_reproduces_the_recorded_values_and_other_settings_change_them():
    same, _ = evaluate_bag(SAMPLE_BAG, rescore_values=True)
    comparison = same.comparison
    assert comparison['compared_steps'] > 100
    assert comparison['r_int_max_abs_difference'] < 1e-12
    assert comparison['r_eff_max_abs_difference'] < 1e-12
    assert comparison['kappa_max_abs_difference'] < 1e-12
    assert comparison['r_eff_finiteness_mismatches'] == 0
    other, _ = evaluate_bag(SAMPLE_BAG, True, RewardSettings(tau=0.3, beta=1.0, max_dist=0.0))
    assert other.values == 'rescored' and other.settings['tau'] == 0.3
    assert other.comparison['r_eff_max_abs_difference'] > 1e-3
    for episode in other.episodes:
        assert math.isfinite(episode.cumulative_r_int)


def test_bands_are_percentiles_over_the_episodes_still_running():
    result = bands([np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0]), np.array([5.0])])
    assert result['median'] == [3.0, 3.0, 3.0]
    assert result['p25'][0] == 2.0 and result['p75'][0] == 4.0
    assert result['p25'][2] == result['p75'][2] == 3.0


def test_a_real_robots_bag_is_scored_with_a_goal_point(real_scans, tmp_path):
    report, series = evaluate_bag(real_scans / 'ccny_scan_tools_demo_ros2', goal=(1.5, 0.0))
    assert report.source == 'scans' and report.values == 'rescored'
    assert len(report.episodes) == 1 and report.episodes[0].steps == 359
    assert report.overall['success_percent'] is None
    assert report.overall['negative_r_int_closer_ratio'] is None
    assert report.episodes[0].goal_visible_percent == 100.0
    # The same as scan_trace over this recording (docs/demo.md): cumulative r_int +0.0064.
    assert round(report.episodes[0].cumulative_r_int, 4) == 0.0064
    assert np.isfinite(series[0]['r_eff']).all()
    assert bag_evaluation.main([str(real_scans / 'cartographer_b0_tiny_ros2'), '-o',
                                str(tmp_path), '--no-figures']) == 0


def test_a_truncated_bag_is_evaluated_up_to_the_damage(tmp_path, capsys):
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = (SAMPLE_BAG / 'sample_navigation1_0.mcap').read_bytes()
    (cut / 'cut_0.mcap').write_bytes(data[:int(len(data) * 0.6)])
    code = bag_evaluation.main([str(cut), '-o', str(tmp_path / 'report'), '--no-figures'])
    assert code == 1
    err = capsys.readouterr().err
    assert 'truncated' in err
    document = json.loads((tmp_path / 'report' / 'report.json').read_text())
    assert document['damage'] and document['overall']['steps'] > 0


def test_bad_arguments_say_what_is_wrong(tmp_path, capsys):
    assert bag_evaluation.main([str(tmp_path / 'nothing')]) == 2
    assert 'no bag at' in capsys.readouterr().err
    copy = tmp_path / 'copy'
    shutil.copytree(SAMPLE_BAG, copy)
    with pytest.raises(ValueError, match='is not a LaserScan topic'):
        evaluate_bag(copy, scan_topic='/odom')
