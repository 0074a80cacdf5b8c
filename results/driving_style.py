"""
How the trained policies drive: speed, throttle, turning and goal visibility per episode.

Written to look into why reff's successful episodes take more steps than PPO's on
navigation1 (results/README.md). Runs each final checkpoint deterministically on
the same new layouts and prints per-method means over the episodes:

    .venv/bin/python results/driving_style.py --runs runs --task navigation1 --episodes 50
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from reff_policy.checkpoint import load_checkpoint, trained_fade_mode, trained_robot_model
from reff_sim.point_env import PointTaskEnv
from reff_sim.tasks import split_task_name


def drive(checkpoint: Path, task: str, level: int, episodes: int, seed: int) -> dict:
    """Return the per-step means of one checkpoint over ``episodes`` layouts."""
    model, _, extra = load_checkpoint(checkpoint)
    # The robot and fade the policy was trained with (the results' runs: first-order, LiDAR).
    env = PointTaskEnv(task, level, robot_model=trained_robot_model(extra),
                       fade_mode=trained_fade_mode(extra))
    speed, throttle, turning, visible, lengths, successes = [], [], [], [], [], []
    for episode in range(episodes):
        observation, info = env.reset(seed=seed + episode)
        for step in range(1000):
            action = model.act_deterministic(torch.from_numpy(observation)[None])[0].numpy()
            observation, _, terminated, _, info = env.step(action)
            speed.append(float(np.hypot(*observation[3:5])))
            throttle.append(float(action[0]))
            turning.append(abs(float(action[1])))
            visible.append(bool(info['goal_visible']))
            if terminated:
                break
        lengths.append(step + 1)
        successes.append(bool(info['success']))
    env.close()
    done = [n for n, ok in zip(lengths, successes) if ok]
    return {'success': 100.0 * np.mean(successes), 'steps': float(np.median(done or [0])),
            'speed': float(np.mean(speed)), 'throttle': float(np.mean(throttle)),
            'turning': float(np.mean(turning)), 'visible': 100.0 * float(np.mean(visible))}


def main() -> None:
    """Print one row per run and the method means."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--runs', type=Path, default=Path('runs'))
    parser.add_argument('--task', default='navigation1')
    parser.add_argument('--methods', nargs='+', default=['ppo', 'reff'])
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3])
    parser.add_argument('--episodes', type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task, level = split_task_name(args.task)
    print(f'{args.task}: {args.episodes} new layouts (seeds 50000+), mean action; speed in m/s')
    print(f'{"run":<22} {"success %":>9} {"median steps":>12} {"speed":>6} {"throttle":>8} '
          f'{"|steer|":>7} {"goal seen %":>11}')
    for method in args.methods:
        rows = []
        for seed in args.seeds:
            path = args.runs / f'{args.task}__{method}__{seed}' / 'final.pt'
            row = drive(path, task, level, args.episodes, 50_000)
            rows.append(row)
            print(f'{method + " seed " + str(seed):<22} {row["success"]:9.1f} '
                  f'{row["steps"]:12.0f} {row["speed"]:6.3f} {row["throttle"]:8.3f} '
                  f'{row["turning"]:7.3f} {row["visible"]:11.1f}')
        mean = {k: np.mean([r[k] for r in rows]) for k in rows[0]}
        print(f'{method + " mean":<22} {mean["success"]:9.1f} {mean["steps"]:12.0f} '
              f'{mean["speed"]:6.3f} {mean["throttle"]:8.3f} {mean["turning"]:7.3f} '
              f'{mean["visible"]:11.1f}')


if __name__ == '__main__':
    main()
