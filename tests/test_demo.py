"""The main job, at a tiny size: `reff_demo` runs the stack, records, evaluates and draws."""

import gzip
import hashlib
import json
import os
from pathlib import Path
import re
import subprocess
import sys

from matplotlib.image import imread
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from conftest import REPO
from reff_bags.bag_metrics import evaluate_bag
from reff_bags.bag_reader import BagError
from reff_bags.bag_writer import BagWriter
from reff_bringup.demo import evaluate_and_draw, main, shipped_checkpoint, TASK_NAMES
from reff_policy.checkpoint import load_checkpoint
from ros_helpers import fresh_domain


def run_demo(*options: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'reff_bringup.demo', *options], cwd=REPO, capture_output=True,
        text=True, timeout=300,
        env=dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(fresh_domain())))


def stamp_of(message: object) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


def read_run(bag: Path) -> tuple[dict[int, dict], list[dict], list[int], set[str]]:
    """Return the bag's step records by stamp, episode records, cmd_vel stamps and topics."""
    records, episodes, commands = {}, [], []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
        wanted = [c for c in reader.connections
                  if c.topic in ('/reff/step', '/reff/episode', '/cmd_vel')]
        for connection, _, raw in reader.messages(connections=wanted):
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == '/cmd_vel':
                commands.append(stamp_of(message))
                continue
            values = {v.key: v.value for v in message.status[0].values}
            if connection.topic == '/reff/step':
                records[stamp_of(message)] = values
            else:
                episodes.append(values)
    return records, episodes, commands, topics


def drawn(path: Path) -> int:
    """Return how many distinct colours a PNG figure has (a blank one has one or two)."""
    image = imread(path)
    assert image.ndim == 3 and min(image.shape[:2]) >= 200, (path, image.shape)
    return len(np.unique(image.reshape(-1, image.shape[2]), axis=0))


def test_demo_runs_one_short_episode_end_to_end(tmp_path):
    bag, output = tmp_path / 'bag', tmp_path / 'out'
    result = run_demo('--episodes', '1', '--max-episode-steps', '40', '--bag', str(bag),
                      '--output', str(output), '--graphs', '2')
    assert result.returncode == 0, result.stdout + result.stderr
    for step in ('[1/4]', '[2/4]', '[3/4]', '[4/4]'):
        assert step in result.stdout
    assert ('[3/4] stopped: sim_node (0), reward_node (0), policy_node (0), recorder_node (0)'
            in result.stdout), result.stdout
    # What the demo saw live: episode 0's outcome, steps, return and cost.
    seen = re.search(r'episode 0 (reached the goal|did not reach the goal) in (\d+) steps '
                     r'\(return ([-+]\d+\.\d\d), cost (\d+)\)', result.stdout)
    assert seen, result.stdout
    success, steps = seen.group(1) == 'reached the goal', int(seen.group(2))
    assert steps == 40 or (success and steps < 40)
    # The offline evaluation of the bag says the same of episode 0.
    report = json.loads((output / 'report.json').read_text())
    first = report['episodes'][0]
    assert (first['episode'], first['complete'], first['success'], first['steps']) == (
        0, True, success, steps)
    assert f'{first["return_ext"]:+.2f}' == seen.group(3)
    assert report['overall']['complete_episodes'] >= 1
    assert '| episodes (complete) |' in result.stdout
    # The bag holds episode 0 whole: its steps 0..N, its episode record, and in lockstep one
    # TwistStamped stamp per non-final observation, that observation's stamp.
    records, episodes, commands, topics = read_run(bag)
    episode0 = sorted(s for s, r in records.items() if r['episode'] == '0')
    assert [int(records[s]['step']) for s in episode0] == list(range(steps + 1))
    assert records[episode0[0]]['episode_start'] == 'True'
    assert records[episode0[-1]]['terminated' if success else 'truncated'] == 'True'
    assert (episodes[0]['episode'], int(episodes[0]['steps']), episodes[0]['success']) == (
        '0', steps, str(success))
    assert f'{float(episodes[0]["return"]):+.2f}' == seen.group(3)
    assert f'{float(episodes[0]["cost"]):.0f}' == seen.group(4)
    # A stamp may come twice: when the stall watchdog re-publishes an observation on a
    # loaded machine, policy_node sends its command for it again (the sim applies one).
    assert set(commands) <= set(records)
    assert sorted({s for s in commands if s <= episode0[-1]}) == episode0[:-1]
    assert {'/reff/step', '/reff/reward', '/reff/world', '/scan/goal', '/cmd_vel'} <= topics
    # The figures are drawn, not blank.
    for figure in ('world_episode_0.png', 'traces.png', 'cumulative_r_int.png',
                   'kappa_change.png', 'trajectories.png'):
        assert drawn(output / figure) > 20, figure
    assert 'world_episode_0.png' in result.stdout  # listed among what was written


@pytest.mark.slow
def test_demo_timeout_stops_and_evaluates_what_was_recorded(tmp_path):
    bag, output = tmp_path / 'bag', tmp_path / 'out'
    result = run_demo('--episodes', '50', '--max-episode-steps', '40', '--bag', str(bag),
                      '--output', str(output), '--timeout', '0')
    assert result.returncode == 0, result.stdout + result.stderr
    # Past the deadline at the first look, before any of the 50 episodes ended.
    assert ('reff_demo: --timeout 0 s reached after 0 episode(s); evaluating what was '
            'recorded') in result.stdout, result.stdout
    # policy_node starts last and may still be importing torch when a deadline of 0 s stops
    # it: Python then ends on the SIGINT itself (-2) before it made any DDS entity.
    assert re.search(r'\[3/4\] stopped: sim_node \(0\), reward_node \(0\), policy_node '
                     r'\((0|-2)\), recorder_node \(0\)', result.stdout), result.stdout
    assert '[4/4] offline evaluation of the bag:' in result.stdout
    # The report is of the bag as it was left (stopped that early, it may hold a few steps
    # or none): its episodes and their steps.
    records, _, _, topics = read_run(bag)
    report = json.loads((output / 'report.json').read_text())
    assert report['damage'] is None
    if '/reff/step' not in topics:
        return  # nothing of the simulator's records was recorded yet
    assert report['source'] == 'stack'
    by_episode = {}
    for stamp in sorted(records):
        by_episode.setdefault(int(records[stamp]['episode']), []).append(records[stamp])
    assert [e['episode'] for e in report['episodes']] == sorted(by_episode)
    assert [e['steps'] for e in report['episodes']] == [
        len(rows) - 1 for _, rows in sorted(by_episode.items())]


def test_a_bag_the_recorder_heard_nothing_in_gives_a_report_of_no_episodes(tmp_path):
    # A run stopped before the recorder found any topic leaves a bag with no topics at all
    # (seen on a slow machine with --timeout 0): the demo reports no episodes, it does not fail.
    bag = tmp_path / 'bag'
    BagWriter(bag).close()
    report, written = evaluate_and_draw(bag, tmp_path / 'out', 40, 2, 'navigation1')
    assert (report.source, report.episodes, report.overall['episodes'], report.damage) == (
        'stack', [], 0, None)
    assert json.loads((tmp_path / 'out' / 'report.json').read_text())['episodes'] == []
    assert [p.name for p in written] == ['report.json', 'report.md', 'cumulative_r_int.png',
                                         'kappa_change.png', 'r_eff.png', 'trajectories.png',
                                         'traces.png']
    # The bag evaluator itself still calls such a bag what it is.
    with pytest.raises(BagError, match='neither reff/step records nor a LaserScan topic'):
        evaluate_bag(bag)


SHIPPED = {name: shipped_checkpoint(name, REPO) for name in TASK_NAMES}
UNSHIPPED = [name for name, path in SHIPPED.items() if path is None]


def test_each_shipped_checkpoint_is_a_reff_policy_of_its_task():
    assert SHIPPED['navigation1'] is not None and SHIPPED['fading1'] is not None
    for name, path in SHIPPED.items():
        if path is None:
            continue
        _, layout, extra = load_checkpoint(REPO / path)
        config = json.loads(extra['config'])
        assert (layout.name, config['method']) == (name, 'reff'), path
        assert (REPO / path).with_name('metrics.csv').is_file()
    # The nine-task grid's run takes over from the pilot's once it is committed, the grid in
    # the paper's setting before its start with the cost at 0.1.
    committed = [grid for grid in ('nine_cost1_2M', 'nine_2M', 'pilot_2M')
                 if (REPO / 'results' / grid / 'runs/navigation1__reff__1/final.pt').is_file()]
    assert shipped_checkpoint('navigation1', REPO).parts[:2] == ('results', committed[0])
    assert shipped_checkpoint('navigation1', REPO / 'nowhere') is None


def _committed_run(runs: Path, name: str, successes: list[bool]) -> None:
    folder = runs / name
    folder.mkdir(parents=True)
    (folder / 'final.pt').write_bytes(b'weights')
    with gzip.open(folder / 'evaluation_200.json.gz', 'wt') as stream:
        json.dump({'checkpoint_sha256': hashlib.sha256(b'weights').hexdigest(),
                   'records': {'success': successes}}, stream)


def test_the_shipped_checkpoint_is_the_best_evaluated_seed(tmp_path):
    runs = tmp_path / 'results/nine_cost1_2M/runs'
    _committed_run(runs, 'building0__reff__1', [True, False, False])
    _committed_run(runs, 'building0__reff__2', [True, True, False])
    _committed_run(runs, 'building0__reff__3', [True, True, False])
    _committed_run(runs, 'building0__ppo__1', [True, True, True])
    # A run still training (no evaluation yet) is not a candidate, nor one retrained since its
    # evaluation.
    (runs / 'building0__reff__4').mkdir()
    (runs / 'building0__reff__4/final.pt').write_bytes(b'weights')
    _committed_run(runs, 'building0__reff__5', [True, True, True])
    (runs / 'building0__reff__5/final.pt').write_bytes(b'retrained')
    assert shipped_checkpoint('building0', tmp_path) == Path(
        'results/nine_cost1_2M/runs/building0__reff__2/final.pt')
    assert shipped_checkpoint('fading0', tmp_path) is None
    # The grid in the paper's setting comes first even where the earlier one scored higher.
    _committed_run(tmp_path / 'results/nine_2M/runs', 'fading0__reff__1', [True])
    assert shipped_checkpoint('fading0', tmp_path).parts[1] == 'nine_2M'
    _committed_run(runs, 'fading0__reff__1', [False])
    assert shipped_checkpoint('fading0', tmp_path).parts[1] == 'nine_cost1_2M'


@pytest.mark.parametrize('options, message', [
    (('--task', UNSHIPPED[0][:-1], '--level', UNSHIPPED[0][-1]) if UNSHIPPED else (),
     f'no shipped checkpoint for {UNSHIPPED[0]}' if UNSHIPPED else ''),
    (('--task', 'fading', '--checkpoint', str(SHIPPED['navigation1'])),
     'was trained on navigation1, not fading1'),
])
def test_the_demo_refuses_a_task_it_has_no_policy_for(options, message, capsys):
    if not options:
        pytest.skip('every task has a shipped checkpoint')
    assert main(list(options)) == 2
    assert message in capsys.readouterr().err
