"""
Training throughput against Stable-Baselines3: env steps per second of a whole PPO run.

On reff/Navigation1-v0 with the default schedule (20 envs x 103 steps per update,
minibatch 512, 4 epochs, one shared 2 x 256 tanh trunk, one torch thread each), ``--updates``
updates (the first one, which loads compiled kernels, left out) of:

* ``reff_train --method ppo`` and ``--method reff`` on the batched env (the default),
* ``reff_train --method ppo --vector-env sync`` (SyncVectorEnv of single envs),
* Stable-Baselines3 PPO with the same settings and network (its features extractor is our
  shared 2 x 256 tanh trunk, linear heads) on ``make_vec_env`` of the same id (DummyVecEnv
  of 20 single envs; the peer; target: ours at least 3x, floor 2.5x).

Then the ceiling: the cost per transition of our PPO update alone (4 epochs over one
rollout), i.e. the steps per second training could reach if the envs cost nothing.
Needs ``stable-baselines3`` (requirements-bench.txt, ``make bench`` installs it).

Run: ``.venv/bin/python bench/bench_train_peer.py [--updates 8]``.
"""

import argparse
import csv
import tempfile
import time

import gymnasium
import numpy as np
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.config import TrainConfig
from reff_policy.ppo_update import ppo_update
from reff_policy.train import Trainer
import reff_sim  # noqa: F401  (registers the envs)

ENV_ID = 'reff/Navigation1-v0'


def ours(method: str, updates: int, vector_env: str, folder: str) -> float:
    """Return our trainer's median env steps per second over updates 2..n."""
    config = TrainConfig(task='navigation', level=1, method=method, seed=0,
                         total_steps=updates * 103 * 20, vector_env=vector_env,
                         output=folder, checkpoint_every=10**6, tensorboard=False)
    trainer = Trainer(config, quiet=True)
    trainer.run()
    with open(trainer.folder / 'metrics.csv') as stream:
        rows = list(csv.DictReader(stream))[1:]
    return float(np.median([float(r['steps_per_second']) for r in rows]))


def stable_baselines(updates: int) -> float:
    """Return SB3 PPO's env steps per second over updates 2..n (same settings)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    class Clock(BaseCallback):
        """Record the time at the start of each rollout."""

        def __init__(self) -> None:
            super().__init__()
            self.starts: list[float] = []

        def _on_rollout_start(self) -> None:
            self.starts.append(time.perf_counter())

        def _on_step(self) -> bool:
            return True

    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class Trunk(BaseFeaturesExtractor):
        """Our network's shared trunk (2 x 256 tanh), so both sides compute the same."""

        def __init__(self, space: gymnasium.spaces.Box) -> None:
            super().__init__(space, 256)
            self.layers = torch.nn.Sequential(
                torch.nn.Linear(space.shape[0], 256), torch.nn.Tanh(),
                torch.nn.Linear(256, 256), torch.nn.Tanh())

        def forward(self, observations: torch.Tensor) -> torch.Tensor:
            return self.layers(observations)

    envs = make_vec_env(ENV_ID, n_envs=20, seed=0)
    model = PPO('MlpPolicy', envs, n_steps=103, batch_size=512, n_epochs=4,
                learning_rate=1e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                vf_coef=0.5, max_grad_norm=0.5, seed=0, device='cpu', verbose=0,
                policy_kwargs={'features_extractor_class': Trunk, 'net_arch': [],
                               'share_features_extractor': True})
    clock = Clock()
    model.learn(total_timesteps=updates * 103 * 20, callback=clock)
    end = time.perf_counter()
    spans = np.diff(clock.starts + [end])[1:]
    envs.close()
    return float(np.median(103 * 20 / spans))


def update_ceiling(repeats: int = 3) -> float:
    """Return transitions per second of our PPO update alone on one rollout's batch."""
    config = TrainConfig()
    probe = gymnasium.make(ENV_ID)
    size = probe.observation_space.shape[0]
    probe.close()
    model = ActorCritic(size, 2, hidden=config.hidden)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, eps=1e-5)
    count = config.rollout_steps * config.num_envs
    generator = torch.Generator().manual_seed(0)
    observations = torch.randn(count, size, generator=generator)
    actions = torch.randn(count, 2, generator=generator)
    with torch.no_grad():
        distribution, _ = model(observations)
        old = distribution.log_prob(actions).sum(-1)
    advantages = torch.randn(count, generator=generator)
    returns = torch.randn(count, generator=generator)
    times = []
    for k in range(repeats):
        begin = time.perf_counter()
        ppo_update(model, optimizer, config, k, observations, actions, old, advantages, returns)
        times.append(time.perf_counter() - begin)
    return count / min(times)


def main() -> None:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--updates', type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        rows = [('reff_train ppo, batched env', ours('ppo', args.updates, 'batched', folder)),
                ('reff_train reff, batched env', ours('reff', args.updates, 'batched', folder)),
                ('reff_train ppo, SyncVectorEnv', ours('ppo', args.updates, 'sync', folder))]
    peer = stable_baselines(args.updates)
    print(f'{ENV_ID}, 20 envs x 103 steps per update, minibatch 512, 4 epochs, one thread; '
          f'median of {args.updates - 1} updates')
    print('| trainer | env steps/s | / Stable-Baselines3 |')
    print('|---|---|---|')
    for name, rate in rows + [('Stable-Baselines3 PPO (DummyVecEnv)', peer)]:
        print(f'| {name} | {rate:,.0f} | {rate / peer:.2f}x |')
    ceiling = update_ceiling()
    print(f'\nceiling: the PPO update alone takes {1e6 / ceiling:.1f} us per transition '
          f'({ceiling:,.0f} transitions/s)')


if __name__ == '__main__':
    main()
