"""RolloutBuffer and the baselines' TransitionRecorder on small hand-made rollouts."""

import numpy as np
import pytest
import torch

from reff_policy.baselines.transitions import TransitionRecorder
from reff_policy.rollout_buffer import RolloutBuffer


def filled(rewards, values, ends, observation_size=1, action_size=1):
    """Return a full (T, E) buffer of these rewards, values and ends (observations 10 t + e)."""
    steps, envs = len(rewards), len(rewards[0])
    buffer = RolloutBuffer(steps, envs, observation_size, action_size)
    for t in range(steps):
        observation = torch.tensor([[10.0 * t + e] * observation_size for e in range(envs)])
        action = -observation[:, :1].repeat(1, action_size)
        buffer.add(observation, action, torch.full((envs,), 0.5 * t), torch.tensor(values[t]),
                   torch.tensor(rewards[t]), np.array(ends[t]))
    return buffer


def test_add_fills_successive_steps_and_refuses_a_full_rollout():
    buffer = RolloutBuffer(2, 3, observation_size=4, action_size=2)
    assert buffer.observations.shape == (2, 3, 4) and buffer.actions.shape == (2, 3, 2)
    assert buffer.ends.dtype == torch.bool and buffer.intrinsic.shape == (2, 3)
    assert buffer.filled == 0 and not buffer.full
    first = buffer.add(torch.ones(3, 4), torch.full((3, 2), 2.0), torch.tensor([1.0, 2, 3]),
                       torch.tensor([4.0, 5, 6]), torch.tensor([7.0, 8, 9]),
                       np.array([False, True, False]))
    second = buffer.add(torch.full((3, 4), 3.0), torch.zeros(3, 2), torch.zeros(3),
                        torch.zeros(3), torch.tensor(-1.0), True)
    assert (first, second) == (0, 1) and buffer.full
    assert buffer.observations[0].eq(1.0).all() and buffer.observations[1].eq(3.0).all()
    assert buffer.actions[0].eq(2.0).all()
    assert buffer.log_probs[0].tolist() == [1.0, 2.0, 3.0]
    assert buffer.values[0].tolist() == [4.0, 5.0, 6.0]
    assert buffer.rewards.tolist() == [[7.0, 8.0, 9.0], [-1.0, -1.0, -1.0]]
    assert buffer.ends.tolist() == [[False, True, False], [True, True, True]]
    with pytest.raises(ValueError, match='full'):
        buffer.add(torch.ones(3, 4), torch.zeros(3, 2), torch.zeros(3), torch.zeros(3),
                   torch.zeros(3), False)
    buffer.clear()
    assert buffer.filled == 0 and not buffer.full
    # The arrays are kept: the next rollout overwrites them step by step.
    assert buffer.rewards[0].tolist() == [7.0, 8.0, 9.0]
    assert buffer.add(torch.ones(3, 4), torch.zeros(3, 2), torch.zeros(3), torch.zeros(3),
                      torch.zeros(3), False) == 0


def test_advantages_are_gae_over_the_rollout_and_stop_at_an_episode_end():
    # gamma = lambda = 0.5. Env 0 runs on: t=1: delta = 2 + 0.5 * 2 - 1 = 2, A = 2;
    # t=0: delta = 1 + 0.5 * 1 - 0.5 = 1, A = 1 + 0.25 * 2 = 1.5. Env 1 ends at t=0:
    # delta = 1 - 0.5, A = 0.5 (nothing flows back across the end).
    buffer = filled(rewards=[[1.0, 1.0], [2.0, 2.0]], values=[[0.5, 0.5], [1.0, 1.0]],
                    ends=[[False, True], [False, False]])
    advantages, returns = buffer.compute_advantages(torch.tensor([2.0, 2.0]), 0.5, 0.5)
    assert advantages.tolist() == [[1.5, 0.5], [2.0, 2.0]]
    assert returns.tolist() == [[2.0, 1.0], [3.0, 3.0]]
    assert buffer.advantages is advantages and buffer.returns is returns


def test_flat_is_step_major_and_needs_the_advantages_first():
    buffer = filled(rewards=[[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]],
                    values=[[0.0, 0.0]] * 3, ends=[[False, False]] * 3,
                    observation_size=2, action_size=3)
    with pytest.raises(ValueError, match='compute_advantages'):
        buffer.flat()
    buffer.compute_advantages(torch.zeros(2), 1.0, 1.0)
    rollout = buffer.flat()
    assert rollout.observations.tolist() == [[0.0, 0.0], [1.0, 1.0], [10.0, 10.0],
                                             [11.0, 11.0], [20.0, 20.0], [21.0, 21.0]]
    assert rollout.actions.shape == (6, 3) and rollout.actions[:, 0].tolist() == [
        -0.0, -1.0, -10.0, -11.0, -20.0, -21.0]
    assert rollout.log_probs.tolist() == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0]
    # gamma = lambda = 1, values 0: each advantage is the sum of the rewards still to come.
    assert rollout.advantages.tolist() == [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]
    assert rollout.returns.tolist() == rollout.advantages.tolist()
    buffer.clear()
    with pytest.raises(ValueError, match='compute_advantages'):
        buffer.flat()


def test_advantages_need_a_full_rollout():
    buffer = RolloutBuffer(2, 1, 1, 1)
    buffer.add(torch.zeros(1, 1), torch.zeros(1, 1), torch.zeros(1), torch.zeros(1),
               torch.zeros(1), False)
    with pytest.raises(ValueError, match='1 of 2 steps'):
        buffer.compute_advantages(torch.zeros(1), 0.99, 0.95)
    with pytest.raises(ValueError, match='steps >= 1'):
        RolloutBuffer(0, 1, 1, 1)


def test_a_bonus_is_stored_and_added_to_the_rewards_with_its_weight():
    buffer = filled(rewards=[[1.0, 2.0], [3.0, 4.0]], values=[[0.0, 0.0]] * 2,
                    ends=[[False, False]] * 2)
    buffer.add_bonus(np.array([[0.5, -0.5], [2.0, 0.0]], dtype=np.float32), weight=0.25)
    assert buffer.intrinsic.dtype == np.float64
    assert buffer.intrinsic.tolist() == [[0.5, -0.5], [2.0, 0.0]]
    assert buffer.rewards.tolist() == [[1.125, 1.875], [3.5, 4.0]]


def test_extras_are_allocated_once_per_name():
    buffer = RolloutBuffer(3, 2, 4, 2)
    goals = buffer.extra('goals', (2,), numpy=True)
    assert isinstance(goals, np.ndarray) and goals.shape == (3, 2, 2)
    assert goals.dtype == np.float64 and not goals.any()
    goals[1, 0] = (5.0, 6.0)
    assert buffer.extra('goals', (2,), numpy=True) is goals
    assert buffer.extras['goals'][1, 0].tolist() == [5.0, 6.0]
    extrinsic = buffer.extra('extrinsic')
    assert torch.is_tensor(extrinsic) and extrinsic.shape == (3, 2)
    assert extrinsic.dtype == torch.float32
    assert sorted(buffer.extras) == ['extrinsic', 'goals']


def test_recorder_keeps_the_true_final_observation_and_positions_in_the_extras():
    buffer = RolloutBuffer(2, 2, observation_size=2, action_size=1)
    recorder = TransitionRecorder(buffer, positions=True)
    assert sorted(buffer.extras) == ['extrinsic', 'goals', 'next_observations',
                                     'next_positions', 'positions']
    recorder.start({'position': np.array([[0.0, 0.0], [1.0, 1.0]]),
                    'goal_position': np.array([[9.0, 9.0], [8.0, 8.0]])})
    # Step 0: env 1 ends; its info is its reset's, its last step in final_obs / final_info.
    recorder.record(0, torch.tensor([0.5, 1.5]), np.array([[1.0, 2.0], [3.0, 4.0]]),
                    np.array([False, True]), {
                        'final_obs': [None, np.array([30.0, 40.0])],
                        'position': np.array([[0.1, 0.0], [5.0, 5.0]]),
                        'goal_position': np.array([[9.0, 9.0], [7.0, 7.0]]),
                        'final_info': {'position': np.array([[0.0, 0.0], [1.2, 1.0]])}})
    recorder.record(1, torch.tensor([2.5, 3.5]), np.array([[5.0, 6.0], [7.0, 8.0]]),
                    np.array([False, False]), {
                        'position': np.array([[0.2, 0.0], [5.5, 5.0]]),
                        'goal_position': np.array([[9.0, 9.0], [7.0, 7.0]])})
    for t in range(2):
        buffer.add(torch.full((2, 2), float(t)), torch.zeros(2, 1), torch.zeros(2),
                   torch.zeros(2), torch.zeros(2), np.array([False, t == 0]))
    batch = recorder.transitions()
    assert batch.next_observations.tolist() == [[[1.0, 2.0], [30.0, 40.0]],
                                                [[5.0, 6.0], [7.0, 8.0]]]
    assert batch.extrinsic.tolist() == [[0.5, 1.5], [2.5, 3.5]]
    assert batch.positions.tolist() == [[[0.0, 0.0], [1.0, 1.0]], [[0.1, 0.0], [5.0, 5.0]]]
    assert batch.next_positions.tolist() == [[[0.1, 0.0], [1.2, 1.0]],
                                             [[0.2, 0.0], [5.5, 5.0]]]
    assert batch.goals.tolist() == [[[9.0, 9.0], [8.0, 8.0]], [[9.0, 9.0], [7.0, 7.0]]]
    # The baseline sees the buffer's own arrays, not copies.
    assert batch.observations is buffer.observations and batch.ends is buffer.ends
    assert batch.next_observations is buffer.extras['next_observations']


def test_recorder_without_positions_keeps_none():
    buffer = RolloutBuffer(1, 1, observation_size=3, action_size=2)
    recorder = TransitionRecorder(buffer, positions=False)
    recorder.start({})
    recorder.record(0, torch.tensor([1.0]), np.array([[1.0, 2.0, 3.0]]), np.array([False]), {})
    buffer.add(torch.zeros(1, 3), torch.zeros(1, 2), torch.zeros(1), torch.zeros(1),
               torch.zeros(1), False)
    batch = recorder.transitions()
    assert batch.positions is None and batch.next_positions is None and batch.goals is None
    assert sorted(buffer.extras) == ['extrinsic', 'next_observations']
    assert batch.next_observations.tolist() == [[[1.0, 2.0, 3.0]]]
