"""Safety-Gymnasium's own Button1 under our trainer: the proxy env and its worker.

The tests that step upstream run where a Safety-Gymnasium venv is named by
REFF_SAFETY_GYM_PYTHON (docs/training.md says how to make one); without it only the
refusal is checked.
"""

import gzip
import json
import os

import numpy as np
import pytest

from reff_policy import benchmark
from reff_policy.config import TrainConfig
from reff_policy.safety_gym import (
    main, PYTHON_VARIABLE, SafetyGymEnv, summary, write_evaluation)
from reff_policy.train import Trainer

PYTHON = os.environ.get(PYTHON_VARIABLE)
needs_upstream = pytest.mark.skipif(not PYTHON, reason=f'{PYTHON_VARIABLE} not set')


def test_without_a_safety_gymnasium_python_the_env_says_what_to_set(monkeypatch):
    monkeypatch.delenv(PYTHON_VARIABLE, raising=False)
    with pytest.raises(ValueError, match=PYTHON_VARIABLE):
        SafetyGymEnv()


def test_the_worker_pays_our_tasks_rules_which_it_cannot_import():
    from reff_policy import safety_gym_worker
    from reff_sim import task_rules

    # The worker runs in the Safety-Gymnasium venv without reff: its copies must agree.
    assert (safety_gym_worker.COST_COEFFICIENT, safety_gym_worker.SPARSE_EVERY) == (
        task_rules.COST_COEFFICIENT, task_rules.RewardRule().sparse_every)
    assert (safety_gym_worker.SPARSE_SCALE, safety_gym_worker.GOAL_BONUS) == (
        task_rules.RewardRule().sparse_scale, task_rules.RewardRule().goal_bonus)


@needs_upstream
def test_upstreams_button1_in_our_layout_with_the_sparse_reward_and_an_end_at_the_goal():
    env = SafetyGymEnv()
    try:
        first, info = env.reset(seed=3)
        again, _ = env.reset(seed=3)
        assert first.shape == (12 + 4 * 32,) and np.array_equal(first, again)
        assert first[2] == pytest.approx(9.81, abs=0.01)  # the accelerometer's gravity
        assert 0.0 <= first[12:].min() and first[12:].max() <= 1.0
        rewards, distances = [], [info['goal_distance']]
        for _ in range(30):
            _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
            rewards.append(reward)
            distances.append(info['goal_distance'])
            assert not truncated
            if terminated:
                break
        # The sparse rule: the progress of step 0 (and of step 25) x10, less 1 for a cost.
        progress = distances[1] - distances[0]
        assert rewards[0] == pytest.approx(-10.0 * progress - 1.0 * info['cost'], abs=0.1)
        assert all(r in (0.0, -1.0) for r in rewards[1:25]) or terminated
    finally:
        env.close()


@needs_upstream
def test_reff_trains_on_it_with_our_reward_core(tmp_path):
    config = TrainConfig(gym_env='reff/SafetyPointButton1-v0', method='reff', seed=1,
                         total_steps=64, num_envs=2, rollout_steps=32, minibatch_size=32,
                         epochs=1, output=str(tmp_path), tensorboard=False)
    metrics = Trainer(config, quiet=True).run()
    assert metrics['global_step'] == 64 and np.isfinite(metrics['value_loss'])
    # Evaluated on upstream's env, the records kept beside the policy.
    final = tmp_path / 'reff_SafetyPointButton1-v0__reff__1' / 'final.pt'
    assert main([str(final), '--episodes', '2']) == 0
    with gzip.open(final.with_name('evaluation_2.json.gz'), 'rt') as stream:
        stored = json.load(stream)
    assert stored['episodes'] == 2 and len(stored['records']['timesteps']) == 2


@needs_upstream
def test_a_policy_of_our_navigation2_runs_on_upstreams_button2_with_its_records_elsewhere(
        tmp_path):
    import torch
    from reff_policy.actor_critic import ActorCritic
    from reff_policy.checkpoint import ObservationLayout, save_checkpoint

    torch.manual_seed(0)
    categories = ('buttons', 'goal', 'hazards', 'gremlins')
    layout = ObservationLayout.of_task('navigation2', categories, 32)
    checkpoint = tmp_path / 'final.pt'
    save_checkpoint(checkpoint, ActorCritic(layout.size), layout, {})
    records = tmp_path / 'zero_shot' / 'button2.json.gz'
    assert main([str(checkpoint), '--episodes', '1', '--env-id', 'SafetyPointButton2-v0',
                 '--records', str(records)]) == 0
    with gzip.open(records, 'rt') as stream:
        assert json.load(stream)['episodes'] == 1
    assert not (tmp_path / 'evaluation_1.json.gz').exists()


def test_an_evaluation_is_kept_beside_its_checkpoint_as_the_grid_keeps_its_own(tmp_path):
    checkpoint = tmp_path / 'final.pt'
    checkpoint.write_bytes(b'weights')
    records = {'success': [True, False, True, True], 'timesteps': [80, 1000, 100, 120],
               'cost': [0.0, 3.0, 1.0, 0.0]}
    assert write_evaluation(checkpoint, 4, records) == tmp_path / 'evaluation_4.json.gz'
    # The grid's reader takes it as its own cache (no evaluation run).
    assert benchmark.evaluation_of(tmp_path, 4) == records
    assert summary(records) == {'episodes': 4, 'success_rate': 75.0, 'timesteps_median': 110.0,
                                'timesteps_p25': 95.0, 'timesteps_p75': 340.0,
                                'cost_mean': 1.0}


EQUAL_TRACES = """
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import safety_gym_worker as worker


def trace(env):
    rng = np.random.default_rng(0)
    out = []
    for seed in range(3):
        observation, _ = env.reset(seed=seed)
        out.append(observation)
        for _ in range(150):
            observation, reward, cost, *_ = env.step(rng.uniform(-1, 1, 2))
            out += [observation, np.array([reward, cost])]
    return np.concatenate(out)


upstream = trace(worker.make('SafetyPointButton1-v0', 32, faster=False))
ours = trace(worker.make('SafetyPointButton1-v0', 32, faster=True))
print(upstream.size, np.array_equal(upstream, ours))
"""


@needs_upstream
def test_the_quicker_layout_and_gremlins_give_upstreams_exact_numbers(tmp_path):
    # Upstream's code first, then the worker's replacements (they patch its classes).
    import subprocess
    from pathlib import Path

    import reff_policy.safety_gym_worker as worker

    done = subprocess.run([PYTHON, '-c', EQUAL_TRACES, str(Path(worker.__file__).parent)],
                          capture_output=True, text=True, timeout=300, check=True)
    size, equal = done.stdout.split()
    assert int(size) == 3 * (140 + 150 * 142) and equal == 'True'
