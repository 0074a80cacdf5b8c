"""
PPO peer check: our PPO (reff_policy.train) against Stable-Baselines3's on Pendulum-v1.

Both train at the same budget with the same PPO settings (4 envs, 1024 steps per
env per update, minibatch 64, 10 epochs, lr 1e-3, gamma 0.9, GAE 0.95, clip 0.2,
no entropy bonus, value coefficient 0.5, gradient norm 0.5, 2 x 256 tanh layers,
actions in [-1, 1] rescaled to the env's bounds), for 3 seeds each; then every
trained policy is evaluated with its mean action on 20 new episodes. The check:
our mean evaluation return is within Stable-Baselines3's spread (its worst seed)
or above it. Differences that remain: our actor and critic share their two
layers (the paper's network), SB3's do not; SB3 clips actions, we rescale.

    .venv/bin/python bench/bench_ppo_peer.py [--steps 200000] [--seeds 1 2 3]
"""

import argparse
from pathlib import Path
import tempfile
import time

import gymnasium
import numpy as np
import torch

from reff_policy.config import TrainConfig
from reff_policy.train import Trainer

ENV = 'Pendulum-v1'
SETTINGS = {'num_envs': 4, 'rollout_steps': 1024, 'minibatch_size': 64, 'epochs': 10,
            'learning_rate': 1e-3, 'gamma': 0.9, 'gae_lambda': 0.95, 'clip': 0.2,
            'value_coefficient': 0.5, 'max_grad_norm': 0.5, 'hidden': 256}


def evaluate(act: object, seed: int, episodes: int = 20) -> float:
    """Return the mean undiscounted return of ``act(observation) -> action in [-1, 1]``."""
    env = gymnasium.wrappers.RescaleAction(gymnasium.make(ENV), -1.0, 1.0)
    returns = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=10_000 * seed + episode)
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(act(observation))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def train_ours(seed: int, steps: int, folder: Path) -> tuple[float, float]:
    """Train our PPO; return (evaluation return, seconds)."""
    config = TrainConfig(gym_env=ENV, method='ppo', seed=seed, total_steps=steps,
                         output=str(folder), tensorboard=False, **SETTINGS)
    begin = time.perf_counter()
    trainer = Trainer(config, quiet=True)
    trainer.run()
    seconds = time.perf_counter() - begin
    model = trainer.model

    def act(observation: np.ndarray) -> np.ndarray:
        tensor = torch.as_tensor(observation, dtype=torch.float32)[None]
        return model.act_deterministic(tensor)[0].numpy()

    return evaluate(act, seed), seconds


def train_sb3(seed: int, steps: int) -> tuple[float, float]:
    """Train Stable-Baselines3's PPO with the same settings; return (return, seconds)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    def make() -> gymnasium.Env:
        return gymnasium.wrappers.RescaleAction(gymnasium.make(ENV), -1.0, 1.0)

    envs = make_vec_env(make, n_envs=SETTINGS['num_envs'], seed=seed)
    model = PPO('MlpPolicy', envs, n_steps=SETTINGS['rollout_steps'],
                batch_size=SETTINGS['minibatch_size'], n_epochs=SETTINGS['epochs'],
                learning_rate=SETTINGS['learning_rate'], gamma=SETTINGS['gamma'],
                gae_lambda=SETTINGS['gae_lambda'], clip_range=SETTINGS['clip'], ent_coef=0.0,
                vf_coef=SETTINGS['value_coefficient'], max_grad_norm=SETTINGS['max_grad_norm'],
                policy_kwargs={'net_arch': {'pi': [256, 256], 'vf': [256, 256]},
                               'activation_fn': torch.nn.Tanh},
                seed=seed, device='cpu', verbose=0)
    begin = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - begin

    def act(observation: np.ndarray) -> np.ndarray:
        action, _ = model.predict(observation, deterministic=True)
        return action

    result = evaluate(act, seed)
    envs.close()
    return result, seconds


def main() -> None:
    """Print the per-seed table and the verdict."""
    parser = argparse.ArgumentParser(description='PPO peer check against Stable-Baselines3')
    parser.add_argument('--steps', type=int, default=200_000)
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3])
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = {'ours': [], 'sb3': []}
    with tempfile.TemporaryDirectory(prefix='bench_ppo_peer_') as scratch:
        print(f'{ENV}, {args.steps} steps per run, evaluation: mean return of 20 new episodes '
              'with the mean action')
        print(f'{"seed":>4} {"ours":>10} {"(s)":>6} {"sb3":>10} {"(s)":>6}')
        for seed in args.seeds:
            ours, ours_seconds = train_ours(seed, args.steps, Path(scratch))
            sb3, sb3_seconds = train_sb3(seed, args.steps)
            rows['ours'].append(ours)
            rows['sb3'].append(sb3)
            print(f'{seed:4d} {ours:10.1f} {ours_seconds:6.0f} {sb3:10.1f} {sb3_seconds:6.0f}',
                  flush=True)
    ours, sb3 = np.array(rows['ours']), np.array(rows['sb3'])
    print(f'mean  ours {ours.mean():.1f} (std {ours.std():.1f}), sb3 {sb3.mean():.1f} '
          f'(std {sb3.std():.1f}; seeds {sb3.min():.1f} to {sb3.max():.1f})')
    verdict = 'met' if ours.mean() >= sb3.min() else 'MISSED'
    print(f'check: our mean {ours.mean():.1f} >= SB3 worst seed {sb3.min():.1f}: [{verdict}]')


if __name__ == '__main__':
    main()
