"""Hand cases for the maths the rest of the suite takes on trust.

Each test is written against the behaviour, on numbers chosen so that the whole
class of a bug gives another value: the trainer's advantages with gamma != lambda,
a truncated episode bootstrapped from its true final observation (never the reset
one), Table 4's count of r_int < 0 while getting closer, Algorithm 2's tau boundary
in the compiled kernels, and the sparse reward's x10 on the goal bonus.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
import gymnasium
from gymnasium import spaces
import numpy as np
import pytest
from rclpy.serialization import serialize_message
import torch

from reff_bags.bag_metrics import evaluate_bag
from reff_bags.bag_writer import BagWriter
from reff_bags.qos_profiles import profile_to_dict
from reff_policy.config import TrainConfig
from reff_policy.train import Trainer
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import build_graph, build_graph_batch, GraphConfig
from reff_reward.scan_model import pseudo_lidar_bearings
from reff_ros import qos
from reff_ros.conversions import ns_to_time
from reff_sim.point_env import PointTaskEnv

# ---------------------------------------------------------------- the trainer's GAE

RESET_FEATURE = -2.0
GAMMA, LAMBDA = 0.9, 0.5


class CountingEnv(gymnasium.Env):
    """One feature: -2 after a reset, 0.5 * t after step t; reward t at step t.

    Episode k terminates after ``schedule[k]`` steps (None: never; a time limit
    may truncate it), so the rollout's episode ends are known by hand.
    """

    observation_space = spaces.Box(-10.0, 10.0, (1,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def __init__(self, schedule: tuple) -> None:
        self.schedule = schedule
        self.episode = -1
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return np.array([RESET_FEATURE], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        ends_at = self.schedule[self.episode % len(self.schedule)]
        observation = np.array([0.5 * self.t], dtype=np.float32)
        return observation, float(self.t), self.t == ends_at, False, {}


# Same episodes, once ended by termination only, once with episode 0 cut by a 3-step limit.
ENVS = {'reff_test/Terminating-v0': ((3, 2, 3), 100),
        'reff_test/Truncating-v0': ((None, 2, None), 3)}
for _env_id, (_schedule, _limit) in ENVS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(_env_id, entry_point=CountingEnv, max_episode_steps=_limit,
                           kwargs={'schedule': _schedule})


def value(feature: float) -> float:
    """Return V(s) of the critic the tests install: 10 tanh(tanh(s[0]))."""
    return 10.0 * math.tanh(math.tanh(feature))


def trainer_rollout(tmp_path, env_id):
    """Run the trainer for one 7-step rollout; return what it hands to the PPO update."""
    config = TrainConfig(gym_env=env_id, method='ppo', seed=2, total_steps=7, num_envs=1,
                         rollout_steps=7, minibatch_size=7, epochs=1, hidden=4,
                         gamma=GAMMA, gae_lambda=LAMBDA, output=str(tmp_path),
                         tensorboard=False)
    trainer = Trainer(config, quiet=True)
    with torch.no_grad():
        for parameter in trainer.model.parameters():
            parameter.zero_()
        # A critic that reads the feature: trunk unit 0 carries tanh(tanh(s)), the head x10.
        trainer.model.trunk[0].weight[0, 0] = 1.0
        trainer.model.trunk[2].weight[0, 0] = 1.0
        trainer.model.critic.weight[0, 0] = 10.0
    seen = {}
    update = trainer._update

    def record(observations, actions, log_probs, advantages, returns):
        seen.update(observations=observations.clone(), advantages=advantages.clone(),
                    returns=returns.clone())
        return update(observations, actions, log_probs, advantages, returns)

    trainer._update = record
    trainer.run()
    # The rollout is the one the hand computation below assumes.
    np.testing.assert_array_equal(seen['observations'][:, 0],
                                  [-2.0, 0.5, 1.0, -2.0, 0.5, -2.0, 0.5])
    return seen


def expected_advantages(final_value: float | None, gamma: float = GAMMA,
                        lam: float = LAMBDA) -> np.ndarray:
    """GAE(gamma, lambda) of the 7-step rollout by hand.

    Steps (feature, reward): episode 0 (-2, 1) (0.5, 2) (1.0, 3), ended by
    termination (``final_value`` None) or a time limit, whose last reward is then
    ``3 + gamma * final_value``; episode 1 (-2, 1) (0.5, 2) terminated; episode 2
    (-2, 1) (0.5, 2), cut by the rollout's end with V(1.0) to follow.
    """
    g, gl = gamma, gamma * lam
    v_reset, v_1, v_2 = value(-2.0), value(0.5), value(1.0)
    last_reward = 3.0 if final_value is None else 3.0 + g * final_value
    a2 = last_reward - v_2
    a1 = 2.0 + g * v_2 - v_1 + gl * a2
    a0 = 1.0 + g * v_1 - v_reset + gl * a1
    a4 = 2.0 - v_1
    a3 = 1.0 + g * v_1 - v_reset + gl * a4
    a6 = 2.0 + g * v_2 - v_1
    a5 = 1.0 + g * v_1 - v_reset + gl * a6
    return np.array([a0, a1, a2, a3, a4, a5, a6])


STATE_VALUES = np.array([value(s) for s in (-2.0, 0.5, 1.0, -2.0, 0.5, -2.0, 0.5)])


def test_trainer_advantages_are_gae_with_gamma_and_lambda_in_their_places(tmp_path):
    seen = trainer_rollout(tmp_path, 'reff_test/Terminating-v0')
    expected = expected_advantages(final_value=None)
    np.testing.assert_allclose(seen['advantages'].numpy(), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(seen['returns'].numpy(), expected + STATE_VALUES,
                               rtol=1e-5, atol=1e-5)
    # gamma and lambda swapped give other advantages: the case tells them apart.
    swapped = expected_advantages(final_value=None, gamma=LAMBDA, lam=GAMMA)
    assert np.abs(swapped - expected).max() > 1.0


def test_trainer_bootstraps_a_truncated_episode_from_its_true_final_observation(tmp_path):
    seen = trainer_rollout(tmp_path, 'reff_test/Truncating-v0')
    # Episode 0 was cut at feature 1.5; the vector env had already reset it to -2.
    expected = expected_advantages(final_value=value(1.5))
    np.testing.assert_allclose(seen['advantages'].numpy(), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(seen['returns'].numpy(), expected + STATE_VALUES,
                               rtol=1e-5, atol=1e-5)
    from_reset = expected_advantages(final_value=value(RESET_FEATURE))
    assert abs(from_reset[2] - expected[2]) > 10.0


# ---------------------------------------------------------------- Table 4

def step_record(stamp_ns: int, values: dict) -> DiagnosticArray:
    message = DiagnosticArray()
    message.header.stamp = ns_to_time(stamp_ns)
    status = DiagnosticStatus(name='reff/step', level=DiagnosticStatus.OK, message='')
    status.values = [KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    message.status = [status]
    return message


# Per episode: (goal distance, r_int) of each step; the first row is the episode start.
TABLE_4_EPISODES = [
    [(2.0, 0.0),
     (1.8, -0.1),    # closer, r_int < 0: counted
     (1.6, 0.2),     # closer, r_int > 0
     (1.9, -0.3),    # farther, r_int < 0
     (1.7, -0.05),   # closer, r_int < 0: counted
     (1.7, -0.1),    # same distance, r_int < 0
     (1.5, 0.0),     # closer, r_int = 0
     (1.6, 0.1),     # farther, r_int > 0
     (1.2, -0.2)],   # closer, r_int < 0: counted
    [(0.9, 0.0),     # starts nearer than the last episode ended: no step across episodes
     (0.8, -0.4),    # closer, r_int < 0: counted
     (1.0, -0.2),    # farther, r_int < 0
     (0.7, 0.3)],    # closer, r_int > 0
]


def test_table_4_counts_negative_r_int_only_while_the_robot_gets_closer(tmp_path):
    folder = tmp_path / 'run'
    with BagWriter(folder) as writer:
        steps = writer.add_topic('/reff/step', 'diagnostic_msgs/msg/DiagnosticArray',
                                 [profile_to_dict(qos.RELIABLE)])
        rewards = writer.add_topic('/reff/reward', 'geometry_msgs/msg/Vector3Stamped',
                                   [profile_to_dict(qos.RELIABLE)])
        stamp = 1_000_000_000
        for episode, rows in enumerate(TABLE_4_EPISODES):
            for step, (distance, r_int) in enumerate(rows):
                stamp += 20_000_000
                last = step == len(rows) - 1
                writer.write(steps, serialize_message(step_record(stamp, {
                    'episode': episode, 'step': step, 'episode_start': step == 0,
                    'r_ext': 0.0, 'success': False, 'terminated': False, 'truncated': last,
                    'goal_distance': distance, 'goal_visible': True})), stamp)
                reward = Vector3Stamped()
                reward.header.stamp = ns_to_time(stamp)
                reward.vector.x, reward.vector.y, reward.vector.z = 1.0, r_int, 0.5
                writer.write(rewards, serialize_message(reward), stamp)
    report, _ = evaluate_bag(folder)
    assert [e.negative_r_int_closer for e in report.episodes] == [3, 1]
    assert [e.steps for e in report.episodes] == [8, 3]
    assert report.overall['negative_r_int_closer'] == 4
    assert report.overall['steps'] == 11
    assert report.overall['negative_r_int_closer_ratio'] == 4 / 11


# ---------------------------------------------------------------- Algorithm 2 at tau

TAU = 0.25
BOUNDARY_CONFIG = GraphConfig(tau=TAU, max_dist=3.0, wrap=True)
BEARINGS = pseudo_lidar_bearings(8)
GOAL_BIN, GOAL_VICINITY = 4, 0.625
# |0.75 - 0.5| is exactly tau; one ulp of the 0.5 either way puts it just under or over.
AT, UNDER, OVER = 0.5, np.nextafter(0.5, 1.0), np.nextafter(0.5, 0.0)


def boundary_graph(first: int, second: int, reading: float):
    """Obstacles lit at ``first`` (0.75) and ``second`` (``reading``), the goal at bin 4."""
    vicinity = np.zeros((2, 8))
    vicinity[0, first] = 0.75
    vicinity[0, second] = reading
    vicinity[1, GOAL_BIN] = GOAL_VICINITY
    return vicinity, build_graph(vicinity, BEARINGS, goal_category=1, config=BOUNDARY_CONFIG)


def node_bins(graph) -> list[list[list[int]]]:
    return [bins.tolist() for bins in graph.bins]


def edge_pairs(graph) -> list[tuple[int, int]]:
    return [(i, j) for i, j, _ in graph.edges()]


def test_the_differences_are_exactly_tau_and_one_ulp_either_side():
    assert 0.75 - AT == TAU
    assert 0.75 - UNDER < TAU < 0.75 - OVER


@pytest.mark.parametrize('first, second', [(0, 1), (1, 0)], ids=['falling', 'rising'])
@pytest.mark.parametrize('reading, joined', [(AT, False), (UNDER, True), (OVER, False)],
                         ids=['at_tau', 'under_tau', 'over_tau'])
def test_neighbouring_readings_split_at_tau_in_the_compiled_graph(first, second, reading,
                                                                  joined):
    _, graph = boundary_graph(first, second, reading)
    start, end = min(first, second), max(first, second)
    if joined:
        # One obstacle node of both bins, its vicinity the larger reading.
        assert node_bins(graph) == [[], [[1, GOAL_BIN]], [[0, start], [0, end]]]
        np.testing.assert_array_equal(graph.categories, [-1, 1, 0])
        assert graph.vicinity.tolist() == [1.0, GOAL_VICINITY, 0.75]
        assert edge_pairs(graph) == [(0, 1), (0, 2), (1, 2)]
        assert graph.representative.tolist() == [False, True, True]
    else:
        # Two obstacle nodes in scan order, joined to each other; the first represents them.
        assert node_bins(graph) == [[], [[1, GOAL_BIN]], [[0, start]], [[0, end]]]
        np.testing.assert_array_equal(graph.categories, [-1, 1, 0, 0])
        vicinity = {first: 0.75, second: reading}
        assert graph.vicinity.tolist() == [1.0, GOAL_VICINITY, vicinity[start], vicinity[end]]
        assert edge_pairs(graph) == [(0, 1), (0, 2), (0, 3), (1, 2), (2, 3)]
        assert graph.representative.tolist() == [False, True, True, False]
    # The agent's edges weigh each node's vicinity.
    assert graph.weights[0, 1:].tolist() == graph.vicinity[1:].tolist()


@pytest.mark.parametrize('reading, joined', [(AT, False), (UNDER, True), (OVER, False)],
                         ids=['at_tau', 'under_tau', 'over_tau'])
def test_the_seam_joins_only_under_tau_in_the_compiled_graph(reading, joined):
    # Bin 7 (``reading``) and bin 0 (0.75) are neighbours across the seam of a full circle.
    _, graph = boundary_graph(0, 7, reading)
    if joined:
        assert node_bins(graph) == [[], [[1, GOAL_BIN]], [[0, 0], [0, 7]]]
        assert edge_pairs(graph) == [(0, 1), (0, 2), (1, 2)]
    else:
        assert node_bins(graph) == [[], [[1, GOAL_BIN]], [[0, 0]], [[0, 7]]]
        assert edge_pairs(graph) == [(0, 1), (0, 2), (0, 3), (1, 2), (2, 3)]


@pytest.mark.parametrize('first, second', [(0, 1), (0, 7)], ids=['neighbours', 'seam'])
def test_the_per_step_reward_path_segments_like_the_graph_at_tau(first, second):
    # The reward's compiled per-step path (no graphs kept) against the graph built above.
    config = RewardConfig(('obstacles', 'goal'), graph=BOUNDARY_CONFIG)
    reward = EffectiveResistanceReward(config, bearings=BEARINGS)
    for reading in (AT, UNDER, OVER):
        vicinity, _ = boundary_graph(first, second, reading)
        fast = reward.evaluate(vicinity[None])
        batch = build_graph_batch(vicinity[None], BEARINGS, 1, BOUNDARY_CONFIG)
        assert fast.resistance.tolist() == batch.effective_resistance().tolist()
    split, _ = boundary_graph(first, second, AT)
    merged, _ = boundary_graph(first, second, UNDER)
    split_resistance = reward.evaluate(split[None]).resistance[0]
    merged_resistance = reward.evaluate(merged[None]).resistance[0]
    assert abs(split_resistance - merged_resistance) > 1e-3


# ---------------------------------------------------------------- the sparse goal bonus

def face_goal(env: PointTaskEnv) -> None:
    goal = env.goal_position
    env.robot.reset(goal[0] - 0.6, goal[1], 0.0)
    env._read_objects()
    env._goal_distance = env._distance_to_goal()


@pytest.mark.parametrize('task', ['fading', 'navigation'])
def test_sparse_reward_pays_ten_times_the_goal_bonus_on_reaching_the_task_goal(task):
    # point_env: sparse = sparse_scale (10) * (progress at t % 25 == 0, else 0, + goal
    # bonus 1.0 when reached); Safety-Gymnasium's reward_goal is 1.0, the paper scales by 10.
    env = PointTaskEnv(task, 0, reward_mode='sparse')
    env.reset(seed=3)
    face_goal(env)
    before = env._goal_distance
    for t in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.6, 0.0]))
        progress = before - info['goal_distance']
        before = info['goal_distance']
        if terminated:
            break
        # On the way, no bonus: the progress of every 25th step only, times 10.
        assert reward == (10.0 * progress if t % 25 == 0 else 0.0), t
    env.close()
    assert terminated and not truncated and info['success'] and info['cost'] == 0.0
    assert t % 25 != 0  # reached between two progress payments: the bonus alone
    assert reward == 10.0
