"""
Table 4 on our checkpoints: how often r_int < 0 while the robot closes on the goal, and why.

Table 4 counts, over 100 rollouts of trained reff policies (20 per seed), the steps where
r_int = -(R_eff(t+1) - R_eff(t)) < 0 although the goal came closer, over all steps. This
prints the same count for each checkpoint given (20 episodes each, the evaluation's seeds
and deterministic actions), then, for the first one, splits the closing steps with the goal
visible at both ends by whether the graph's node count changed over the step:

    .venv/bin/python results/table4_r_int.py results/pilot_2M/runs/*__reff__*/final.pt
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from reff_policy.checkpoint import (
    load_checkpoint, trained_layout_mode, trained_reward, trained_robot_model)
from reff_policy.evaluate import (
    evaluate_checkpoint, EVALUATION_SEED, make_task_env, rint_negative_closer_ratio)
from reff_reward.effective_resistance_reward import EffectiveResistanceReward


def closing_steps(path: Path, episodes: int) -> np.ndarray:
    """Return per closing step (goal visible before and after): r_int, node count changed."""
    model, layout, extra = load_checkpoint(path)
    env = make_task_env(layout.task, layout.level, 1000, 'render', trained_robot_model(extra),
                        trained_layout_mode(extra))
    base = env.unwrapped
    core = EffectiveResistanceReward(trained_reward(extra, base.categories, base.max_dist),
                                     bearings=base.bearings)

    def graph(observation: np.ndarray) -> tuple[float, bool, int]:
        metrics = core.evaluate(base.lidar_view(observation)[None].astype(np.float64),
                                keep_graphs=True)
        return (float(metrics.resistance[0]), bool(metrics.goal_visible[0]),
                int(metrics.graphs.valid[0].sum()))

    rows = []
    for episode in range(episodes):
        observation, info = env.reset(seed=EVALUATION_SEED + episode)
        before, distance, done = graph(observation), info['goal_distance'], False
        while not done:
            with torch.no_grad():
                action = model.act_deterministic(torch.as_tensor(observation[None]))[0]
            observation, _, terminated, truncated, info = env.step(action.numpy())
            after = graph(observation)
            if before[1] and after[1] and info['goal_distance'] < distance:
                rows.append((before[0] - after[0], float(after[2] != before[2])))
            before, distance, done = after, info['goal_distance'], terminated or truncated
    env.close()
    return np.array(rows)


def main() -> None:
    """Print Table 4's count per checkpoint and the first one's split."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('checkpoints', nargs='+', type=Path)
    parser.add_argument('--episodes', type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f'{"checkpoint":<70} {"J_neg":>6} {"J":>6} {"ratio":>7}')
    for path in args.checkpoints:
        records = evaluate_checkpoint(path, args.episodes)
        print(f'{str(path):<70} {sum(records["rint_negative_closer"]):>6} '
              f'{sum(records["steps"]):>6} {rint_negative_closer_ratio(records):>7.4f}',
              flush=True)
    rows = closing_steps(args.checkpoints[0], args.episodes)
    negative, changed = rows[:, 0] < 0.0, rows[:, 1] > 0.0
    print(f'\n{args.checkpoints[0]}: {len(rows)} closing steps with the goal in view, '
          f'r_int < 0 on {negative.mean():.3f} of them')
    for label, mask in (('node count changed', changed), ('node count the same', ~changed)):
        print(f'  {label:<20} {mask.sum():>5} steps, r_int < 0 on {negative[mask].mean():.3f}')
    print(f'  median |r_int|: {np.median(-rows[negative, 0]):.4f} where negative, '
          f'{np.median(rows[~negative, 0]):.4f} where positive')


if __name__ == '__main__':
    main()
