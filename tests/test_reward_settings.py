"""The reward's tunables have their defaults in one place, and every front end uses them."""

import inspect
import re

import pytest

from conftest import REPO
from reff_policy.config import config_from_arguments, parser_for, TrainConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import RewardWeights
from reff_reward.reward_settings import DEFAULTS, RewardSettings
from reff_reward.scan_set_reward import ScanSetSettings
from reff_sim.point_env import PointTaskEnv
from reff_sim.vector_env import PointTaskVectorEnv


def test_the_defaults_are_the_papers():
    assert (DEFAULTS.tau, DEFAULTS.alpha, DEFAULTS.beta, DEFAULTS.max_dist) == (
        0.1, 10.0, 5.0, 3.0)
    assert DEFAULTS.graph() == GraphConfig() and DEFAULTS.weights() == RewardWeights()


def test_every_front_end_takes_them():
    assert TrainConfig().reward == DEFAULTS
    scans = ScanSetSettings(('obstacles',))
    assert (scans.tau, scans.alpha, scans.beta) == (DEFAULTS.tau, DEFAULTS.alpha, DEFAULTS.beta)
    for env in (PointTaskEnv, PointTaskVectorEnv):
        assert inspect.signature(env).parameters['max_dist'].default == DEFAULTS.max_dist


def test_scan_set_settings_build_the_core_config_from_the_schema():
    settings = ScanSetSettings(('obstacles',), goal_category='', tau=0.08, alpha=2.0, beta=1.0)
    core = settings.reward_config(max_dist=4.0, wrap=True)
    assert core.graph == RewardSettings(0.08, 2.0, 1.0, 4.0).graph(wrap=True)
    assert core.weights == RewardWeights(alpha=2.0, beta=1.0)


def test_no_source_types_a_default_of_its_own():
    # A literal default beside a tunable's name is a second copy of the schema (max_dist 0
    # is the reward node's "each scan's range_max", not a range; rendering's alpha is opacity).
    pattern = re.compile(r"(\b(tau|alpha|beta|max_dist): float = [1-9]|\('(tau|alpha|beta)', \d)"
                         r'|\d if (tau|alpha|beta) is None'
                         r"|'--(tau|alpha|beta)', type=float, default=\d|'max_dist': '?[1-9]")
    sources = sorted(path for path in (REPO / 'ros_ws' / 'src').glob('*/**/*.py')
                     if path.name != 'rendering.py')
    assert len(sources) > 50
    found = [f'{path.relative_to(REPO)}:{n}: {line.strip()}' for path in sources
             for n, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, found


def test_reff_train_takes_the_settings_under_their_own_names():
    parser = parser_for(TrainConfig, 'test')
    arguments = vars(parser.parse_args(['--tau', '0.08', '--alpha', '2', '--max-dist', '4']))
    config = config_from_arguments(TrainConfig, arguments)
    assert config.reward == RewardSettings(tau=0.08, alpha=2.0, beta=5.0, max_dist=4.0)
    with pytest.raises(SystemExit):
        parser.parse_args(['--reward-tau', '0.08'])
