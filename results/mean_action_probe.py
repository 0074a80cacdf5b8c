"""
What a checkpoint's mean action does: per episode, the goal distance and the clipped mean action.

Section 5 evaluates the deterministic mean action. For each of ``--episodes`` episodes (the
evaluation's seeds) this prints success, length, the goal distance at the start, its minimum
and at the end, and the mean and spread of the clipped action (throttle, steering) over the
episode's second half: a steering spread of 0 at +-1 is a robot circling at full lock. Then the
policy's Gaussian over every state visited: its mean before clipping, and its std.

    .venv/bin/python results/mean_action_probe.py \
        results/nine_cost1_2M/runs/navigation0__reff__1/final.pt --episodes 5
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from reff_policy.checkpoint import (
    load_checkpoint, trained_fade_mode, trained_layout_mode, trained_robot_model)
from reff_policy.evaluate import EVALUATION_SEED, make_task_env


def main() -> None:
    """Roll the checkpoint's mean action and print what it does."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('checkpoint', type=Path)
    parser.add_argument('--episodes', type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, layout, extra = load_checkpoint(args.checkpoint)
    env = make_task_env(layout.task, layout.level, 1000, trained_fade_mode(extra),
                        trained_robot_model(extra), trained_layout_mode(extra))
    means, stds = [], []
    for episode in range(args.episodes):
        observation, info = env.reset(seed=EVALUATION_SEED + episode)
        distances, actions = [info['goal_distance']], []
        for _ in range(1000):
            with torch.no_grad():
                distribution, _ = model(torch.as_tensor(observation[None]))
            means.append(distribution.mean.numpy()[0])
            stds.append(distribution.stddev.numpy()[0])
            action = np.clip(means[-1], -1.0, 1.0)
            actions.append(action)
            observation, _, terminated, truncated, info = env.step(action)
            distances.append(info['goal_distance'])
            if terminated or truncated:
                break
        late = np.array(actions[len(actions) // 2:])
        print(f"episode {episode}: success {bool(info['success'])}, {len(actions)} steps, "
              f'goal distance {distances[0]:.2f} m, min {min(distances):.2f}, '
              f'end {distances[-1]:.2f}; clipped action over the second half: '
              f'mean {late.mean(0).round(2)}, std {late.std(0).round(2)}')
    print(f'the Gaussian over {len(means)} states: mean before clipping '
          f'{np.mean(means, 0).round(2)} (min {np.min(means, 0).round(2)}, max '
          f'{np.max(means, 0).round(2)}), std {np.mean(stds, 0).round(2)}')


if __name__ == '__main__':
    main()
