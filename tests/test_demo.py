"""The main job, at a tiny size: `reff_demo` runs the stack, records, evaluates and draws."""

import json
import os
import subprocess
import sys

from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from conftest import REPO
from ros_helpers import fresh_domain


def test_demo_runs_one_short_episode_end_to_end(tmp_path):
    bag, output = tmp_path / 'bag', tmp_path / 'out'
    result = subprocess.run(
        [sys.executable, '-m', 'reff_policy.demo', '--episodes', '1', '--max-episode-steps',
         '40', '--bag', str(bag), '--output', str(output), '--graphs', '2'],
        cwd=REPO, capture_output=True, text=True, timeout=300,
        env=dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(fresh_domain())))
    assert result.returncode == 0, result.stdout + result.stderr
    for step in ('[1/4]', '[2/4]', '[3/4]', '[4/4]'):
        assert step in result.stdout
    assert 'episode 0 ' in result.stdout and '| episodes (complete) |' in result.stdout
    report = json.loads((output / 'report.json').read_text())
    first = report['episodes'][0]
    assert first['complete'] and first['steps'] <= 40
    assert report['overall']['complete_episodes'] >= 1
    for figure in ('world_episode_0.png', 'traces.png', 'cumulative_r_int.png',
                   'kappa_change.png', 'trajectories.png'):
        assert (output / figure).stat().st_size > 10_000, figure
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
    assert {'/reff/step', '/reff/reward', '/reff/world', '/scan/goal', '/cmd_vel'} <= topics
