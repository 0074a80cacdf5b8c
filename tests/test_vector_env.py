"""The batched env: N envs in one PyBullet world give what N single envs give."""

import gymnasium
from gymnasium.vector import AutoresetMode
import numpy as np
import pytest

from reff_policy.config import TrainConfig
from reff_policy.train import make_envs
import reff_sim
from reff_sim.scripted_planner import planner_action, planner_actions
from reff_sim.vector_env import ENV_SPACING, PointTaskVectorEnv


def single_envs(env_id: str, num_envs: int, **kwargs: object) -> gymnasium.vector.VectorEnv:
    """Return the peer: a SyncVectorEnv of the id's single envs, as the trainer built them."""
    return gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode='sync',
                              vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP},
                              wrappers=[gymnasium.wrappers.RecordEpisodeStatistics], **kwargs)


def touched(batched: PointTaskVectorEnv, single: gymnasium.vector.VectorEnv) -> np.ndarray:
    """Return, per env, whether its robot touches anything in either simulation now."""
    objects, scenery = batched._touching()
    mine = objects.any(axis=1) | scenery
    theirs = np.array([bool(env.unwrapped.world.touching(env.unwrapped.robot.body))
                       for env in single.envs])
    return mine | theirs


def flat(info: dict, prefix: str = '') -> dict:
    """Return the info's arrays by dotted key (final_info and episode nested)."""
    out = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out.update(flat(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out


CASES = [
    ('reff/Navigation1-v0', {}),
    ('reff/Fading2-v0', {}),
    ('reff/Building2-v0', {}),
    ('reff/Fading1-v0', {'fade_mode': 'lidar', 'graph_lidar': 'unaliased'}),
    ('reff/Navigation2-v0', {'robot_model': 'first_order', 'reward_mode': 'dense'}),
    ('reff/Building1-v0', {'lidar_type': 'natural'}),
]


@pytest.mark.parametrize(('env_id', 'kwargs'), CASES,
                         ids=[f'{env_id[5:-3]}-{"-".join(kwargs.values()) or "default"}'
                              for env_id, kwargs in CASES])
def test_the_same_seeds_and_actions_give_what_the_single_envs_give_until_a_contact(
        env_id, kwargs):
    n, steps = 3, 150
    batched = gymnasium.make_vec(env_id, num_envs=n, max_episode_steps=60, **kwargs)
    single = single_envs(env_id, n, max_episode_steps=60, **kwargs)
    assert isinstance(batched, PointTaskVectorEnv)
    first, first_info = batched.reset(seed=11)
    peer, peer_info = single.reset(seed=11)
    # Equal but for rounding; the natural LiDAR's ray casts against convex shapes (boxes)
    # converge to a tolerance that depends on where the env sits (k * ENV_SPACING along x).
    atol = 2e-3 if kwargs.get('lidar_type') == 'natural' else 1e-5
    np.testing.assert_allclose(first, peer, atol=atol)
    assert first_info.keys() == peer_info.keys()
    rng = np.random.default_rng(5)
    clean = np.ones(n, dtype=bool)  # no contact yet in the env's current episode
    compared = ended_compared = 0
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        mine, theirs = batched.step(actions), single.step(actions)
        clean &= ~touched(batched, single)
        mine_info, their_info = flat(mine[4]), flat(theirs[4])
        assert mine_info.keys() == their_info.keys()
        ended = theirs[2] | theirs[3]
        for k in np.flatnonzero(clean):
            compared += 1
            np.testing.assert_allclose(mine[0][k], theirs[0][k], atol=atol)
            for part in (1, 2, 3):
                np.testing.assert_allclose(mine[part][k], theirs[part][k], atol=atol)
            for key, value in their_info.items():
                if key.endswith('final_obs'):
                    if ended[k]:
                        np.testing.assert_allclose(mine_info[key][k], value[k], atol=atol)
                elif not key.endswith('.t'):  # episode time: wall clock
                    np.testing.assert_allclose(np.asarray(mine_info[key][k], dtype=float),
                                               np.asarray(value[k], dtype=float), atol=atol,
                                               err_msg=key)
            ended_compared += bool(ended[k])
        clean |= ended
    assert compared > steps and ended_compared >= 3


@pytest.mark.parametrize('env_id', ['reff/Navigation1-v0'])
def test_with_contacts_the_scripted_planner_does_as_well_as_in_the_single_envs(env_id):
    # Contacts are solved in one world instead of N, so an episode with one may differ in
    # its last digits and then anywhere; over 40 layouts the planner's record must not.
    layouts = 40
    batched = gymnasium.make_vec(env_id, num_envs=layouts)
    batched.reset(seed=0)
    success, length = np.zeros(layouts, bool), np.zeros(layouts, int)
    done = np.zeros(layouts, bool)
    while not done.all():
        *_, terminated, truncated, info = batched.step(planner_actions(batched))
        ended = (terminated | truncated) & ~done
        if not ended.any():
            continue
        success[ended] = info['final_info']['success'][ended]
        length[ended] = info['final_info']['episode']['l'][ended]
        done |= ended
    peer_success, peer_length = [], []
    for k in range(layouts):
        env = gymnasium.make(env_id)
        env.reset(seed=k)
        for step in range(1, 1001):
            *_, terminated, truncated, info = env.step(planner_action(env.unwrapped))
            if terminated or truncated:
                break
        peer_success.append(info['success'])
        peer_length.append(step)
        env.close()
    assert abs(success.mean() - np.mean(peer_success)) <= 0.05
    assert abs(np.median(length) - np.median(peer_length)) <= 0.1 * np.median(peer_length)
    assert (length == np.array(peer_length)).mean() >= 0.75


def test_next_step_autoreset_resets_on_the_step_after_the_end():
    envs = PointTaskVectorEnv(2, 'navigation', 0, max_episode_steps=3,
                              autoreset_mode=AutoresetMode.NEXT_STEP)
    envs.reset(seed=0)
    actions = np.zeros((2, 2), dtype=np.float32)
    for _ in range(2):
        *_, truncated, info = envs.step(actions)
        assert not truncated.any() and 'episode' not in info
    *_, truncated, info = envs.step(actions)
    assert truncated.all() and info['episode']['l'].tolist() == [3, 3]
    observations, rewards, terminated, truncated, info = envs.step(actions)
    assert rewards.tolist() == [0.0, 0.0] and not (terminated | truncated).any()
    first, _ = PointTaskVectorEnv(2, 'navigation', 0).reset(seed=0)
    assert not np.array_equal(observations, first)  # a new layout, from the same streams
    assert envs.step(actions)[3].tolist() == [False, False]


def test_every_id_has_the_batched_env_and_its_spaces():
    for env_id in reff_sim.ENV_IDS:
        envs = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode='vector_entry_point')
        single = gymnasium.make(env_id)
        assert isinstance(envs, PointTaskVectorEnv)
        assert envs.single_observation_space == single.observation_space
        assert envs.observation_space.shape == (2,) + single.observation_space.shape
        assert envs.max_episode_steps == 1000
        envs.close()
        envs.close()
        single.close()


def test_envs_are_kept_apart_and_each_reports_its_own_frame():
    envs = PointTaskVectorEnv(3, 'building', 2)
    envs.reset(seed=4)
    assert np.abs(envs.pose[:, :2]).max() < 2.5  # arena coordinates, not world ones
    assert ENV_SPACING > 2 * (4.0 + 0.5) + 3.0  # two scenery rings and a LiDAR's reach


def test_bad_input_is_refused_with_a_reason():
    with pytest.raises(ValueError, match='num_envs'):
        PointTaskVectorEnv(0)
    with pytest.raises(ValueError, match='does not render'):
        PointTaskVectorEnv(2, render_mode='rgb_array')
    with pytest.raises(ValueError, match='robot_model'):
        PointTaskVectorEnv(2, robot_model='wheels')
    with pytest.raises(ValueError, match='autoreset_mode'):
        PointTaskVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)
    envs = PointTaskVectorEnv(2)
    with pytest.raises(RuntimeError, match='reset'):
        envs.step(np.zeros((2, 2)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match='shape'):
        envs.step(np.zeros(2))
    with pytest.raises(ValueError, match='finite'):
        envs.step(np.array([[0.0, np.nan], [0.0, 0.0]]))


def test_the_trainer_steps_the_batched_env_unless_told():
    from reff_policy.baselines import make_baseline

    assert isinstance(make_envs(TrainConfig(num_envs=2, method='ppo')), PointTaskVectorEnv)
    # The goal-setting baselines too, their goal source in the batched env.
    for method in ('mega', 'gcpo'):
        config = TrainConfig(num_envs=2, method=method)
        baseline = make_baseline(config, 140, 2)
        envs = make_envs(config, baseline)
        assert isinstance(envs, PointTaskVectorEnv) and envs.goal_source is baseline.goals
        assert envs.positions
        envs.close()
    assert isinstance(make_envs(TrainConfig(num_envs=2, method='ppo', vector_env='sync')),
                      gymnasium.vector.SyncVectorEnv)
    reff = make_envs(TrainConfig(num_envs=2, method='reff'))
    assert isinstance(reff.unwrapped, PointTaskVectorEnv)
    _, info = reff.reset(seed=0)
    assert np.isfinite(info['r_eff']).all()
    with pytest.raises(ValueError, match='vector_env'):
        TrainConfig(vector_env='async')


def mask_key(key: str) -> str:
    """Return the key of the mask that says which sub-environments carry ``key``."""
    head, _, last = key.rpartition('.')
    if last.startswith('_'):
        return key  # a mask masks itself
    return f'{head}._{last}' if head else f'_{last}'


class Alternating:
    """A goal source of fixed habits, for both sides of a comparison.

    By the spawn position (the same on both sides, whatever another robot did): 0.9 m
    ahead of the spawn for 60 steps; 0.9 m to its left for 60; none; 3 m behind for 25
    steps (too far: its time runs out). Reached within 0.3 m; the second and fourth kinds
    end the episode when reached.
    """

    def __init__(self) -> None:
        self.calls = 0

    def choose(self, position: np.ndarray) -> object | None:
        from reff_policy.baselines.mega import BehaviourGoal

        self.calls += 1
        turn = int(abs(position[0]) * 1000.0) % 4
        if turn == 3:
            return None
        offset, steps = {1: ((0.9, 0.0), 60), 2: ((0.0, 0.9), 60), 0: ((-3.0, 0.0), 25)}[turn]
        return BehaviourGoal(position + np.array(offset), 0.3, steps, terminate=turn != 1)


def test_behaviour_goals_in_the_batched_env_are_the_single_envs_with_the_goal_wrapper():
    from reff_policy.baselines.goal_wrappers import BehaviourGoalWrapper, PositionInfo

    n, steps = 4, 600
    batched = gymnasium.make_vec('reff/Navigation1-v0', num_envs=n, max_episode_steps=150,
                                 positions=True, goal_source=Alternating())
    peer_source = Alternating()
    single = gymnasium.make_vec(
        'reff/Navigation1-v0', num_envs=n, vectorization_mode='sync', max_episode_steps=150,
        vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP},
        wrappers=[lambda env: BehaviourGoalWrapper(env, peer_source), PositionInfo,
                  gymnasium.wrappers.RecordEpisodeStatistics])
    first, first_info = batched.reset(seed=3)
    peer, peer_info = single.reset(seed=3)
    np.testing.assert_allclose(first, peer, atol=1e-5)
    assert first_info.keys() == peer_info.keys()
    assert first_info['behaviour_goal'].tolist() == peer_info['behaviour_goal'].tolist()
    # A robot that touched something may drift from its peer (contacts are approximate):
    # it is compared again once both sides start its same next episode on the same step.
    clean = np.ones(n, dtype=bool)
    episodes_mine, episodes_theirs = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    reached = ended_by_reaching = compared = expired = 0
    for _ in range(steps):
        pursuing = batched.unwrapped._pursuing.copy()
        # Steer at the goal each robot pursues (the same actions to both).
        goal = batched._pursued_goal()
        x, y, yaw = batched.pose.T
        turn = np.angle(np.exp(1j * (np.arctan2(goal[:, 1] - y, goal[:, 0] - x) - yaw)))
        actions = np.stack([np.full(n, 0.08), np.clip(2.0 * turn, -1, 1)], axis=1)
        mine, theirs = batched.step(actions), single.step(actions)
        clean &= ~touched(batched, single)
        expired += int((pursuing & ~batched.unwrapped._pursuing & ~mine[2] & ~mine[3]
                        & ~mine[4]['behaviour_goal_reached']).sum())
        mine_info, their_info = flat(mine[4]), flat(theirs[4])
        if clean.all():
            assert mine_info.keys() == their_info.keys()
        ended = theirs[2] | theirs[3]
        for k in np.flatnonzero(clean):
            compared += 1
            for part in (0, 1, 2, 3):
                np.testing.assert_allclose(mine[part][k], theirs[part][k], atol=1e-5)
            # A robot that touched something may end an episode the other side does not:
            # an info key only one side has must then be masked off for this clean robot.
            for one, other in ((mine_info, their_info), (their_info, mine_info)):
                for key in one.keys() - other.keys():
                    assert not one[mask_key(key)][k], (key, k)
            for key, value in their_info.items():
                if key not in mine_info:
                    continue
                if key.endswith('final_obs'):
                    if ended[k]:
                        np.testing.assert_allclose(mine_info[key][k], value[k], atol=1e-5)
                elif not key.endswith('.t'):
                    np.testing.assert_allclose(np.asarray(mine_info[key][k], dtype=float),
                                               np.asarray(value[k], dtype=float), atol=1e-5,
                                               err_msg=key)
            hit = their_info.get('final_info.behaviour_goal_reached', np.zeros(n))[k] if ended[
                k] else their_info['behaviour_goal_reached'][k]
            reached += bool(hit)
            ended_by_reaching += bool(ended[k] and hit)
        episodes_mine += mine[2] | mine[3]
        episodes_theirs += ended
        clean |= ended & (mine[2] | mine[3]) & (episodes_mine == episodes_theirs)
    assert compared > steps and reached >= 4 and ended_by_reaching >= 1 and expired >= 1, (
        compared, reached, ended_by_reaching, expired)
    assert batched.unwrapped.goal_source.calls > n and peer_source.calls > n
