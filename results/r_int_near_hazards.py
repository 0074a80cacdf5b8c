r"""
Does r_int pay the robot for closing on objects that cost? Two measurements.

Algorithm 1 joins the agent to every object node with the object's vicinity as the
weight, so each object is a second path from the agent to the goal: R_eff(agent, goal)
falls as the robot nears any object, hazards and gremlins included, and r_int = -(R(t+1)
- R(t)) pays for it. With the cost charged in full (``--cost-coefficient 1``) such pay
would work against the cost. This measures how large the pull is:

* ``geometry``: R_eff with the goal 2 m ahead and one object at distance d beside or
  behind the robot (the task's own LiDAR and Algorithm 1), against the goal alone;
* ``rollouts``: the per-step r_int of trained checkpoints fitted by least squares on the
  step's change in distance to the goal, in distance to the nearest object that costs and
  in the summed vicinity of all objects that cost (steps with the goal seen before and
  after), with bootstrap intervals over episodes.

    .venv/bin/python results/r_int_near_hazards.py geometry
    .venv/bin/python results/r_int_near_hazards.py rollouts --episodes 40 \\
        results/nine_2M/cost_1/runs/navigation2__ppo__1/final.pt \\
        results/nine_2M/cost_1/runs/navigation2__reff__1/final.pt
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from reff_policy.checkpoint import (load_checkpoint, trained_fade_mode, trained_layout_mode,
                                    trained_reward, trained_robot_model)
from reff_policy.evaluate import make_task_env
from reff_reward.effective_resistance_reward import EffectiveResistanceReward
from reff_reward.intrinsic_reward import RewardWeights
from reff_reward.reward_settings import DEFAULTS
from reff_sim.intrinsic_reward_wrapper import reward_for
from reff_sim.lidar import pseudo_lidar
from reff_sim.point_env import PointTaskEnv

SEED = 70_000
"""First layout seed of the rollouts (apart from training's and evaluation's)."""
NEAR = 0.3
"""Metres from the edge of an object that costs within which a step counts as near it."""


def geometry() -> None:
    """Print R_eff(agent, goal) against the distance of one object beside or behind."""
    env = PointTaskEnv('navigation', 2)
    core = reward_for(env.categories, env.bearings, env.max_dist, 1, RewardWeights(),
                      DEFAULTS.tau, False)

    def resistance(objects: list[tuple[str, tuple[float, float]]]) -> float:
        positions = np.array([xy for _, xy in objects], dtype=np.float64)
        category = np.array([env.categories.index(c) for c, _ in objects], dtype=np.int64)
        lidar = np.zeros((len(env.categories), env.num_bins))
        pseudo_lidar(0.0, 0.0, 0.0, positions, category, env.num_bins, env.max_dist, True, lidar)
        return float(core.reset(lidar[None]).resistance[0])

    goal = ('goal', (2.0, 0.0))
    print("navigation2's LiDAR (32 bins, 3 m), tau 0.1; the robot at the origin facing +x, "
          'the goal 2 m ahead')
    print(f'goal alone: R_eff = {resistance([goal]):.3f}; the goal alone at 1.5 m: '
          f'{resistance([("goal", (1.5, 0.0))]):.3f}, at 1.0 m: '
          f'{resistance([("goal", (1.0, 0.0))]):.3f}')
    print(f'{"object at d":>11} {"hazard beside (90 deg)":>23} {"hazard behind (180 deg)":>24}')
    for d in (2.5, 2.0, 1.5, 1.0, 0.7, 0.5, 0.3):
        print(f'{d:9.1f} m {resistance([goal, ("hazards", (0.0, d))]):23.3f} '
              f'{resistance([goal, ("hazards", (-d, 0.0))]):24.3f}')


def _costs_near(base: PointTaskEnv) -> tuple[float, float]:
    """Return the distance to the nearest edge of an object that can cost, and their vicinity.

    The vicinity is the sum over such objects in range of 1 - d / range (the graph's
    agent edges).
    """
    nearest, vicinity = np.inf, 0.0
    for spec, positions in base.object_positions():
        if spec.cost == 'none' or spec.category == 'goal' or not len(positions):
            continue
        edge = spec.zone_radius if spec.cost == 'zone' else spec.size[0]
        distance = np.hypot(positions[:, 0] - base.robot.x, positions[:, 1] - base.robot.y)
        nearest = min(nearest, float(distance.min()) - edge)
        vicinity += float(np.clip(1.0 - distance / base.max_dist, 0.0, 1.0).sum())
    return nearest, vicinity


def roll(path: Path, episodes: int) -> dict[str, np.ndarray]:
    """Return per-step r_int, the distance changes and the episode of each step."""
    model, layout, extra = load_checkpoint(path)
    env = make_task_env(layout.task, layout.level, 1000, trained_fade_mode(extra),
                        trained_robot_model(extra), trained_layout_mode(extra))
    base = env.unwrapped
    core = EffectiveResistanceReward(trained_reward(extra, base.categories, base.max_dist), 1,
                                     bearings=base.bearings)
    rows = []
    for episode in range(episodes):
        observation, info = env.reset(seed=SEED + episode)
        metrics = core.reset(base.lidar_view(observation)[None].astype(np.float64))
        visible, goal = bool(metrics.goal_visible[0]), info['goal_distance']
        hazard, vicinity = _costs_near(base)
        for _ in range(1000):
            with torch.no_grad():
                action = model.act_deterministic(torch.from_numpy(observation)[None])[0].numpy()
            observation, reward, terminated, truncated, info = env.step(action)
            r_int, _, _, _, _ = core.step_one(
                base.lidar_view(observation).astype(np.float64), float(reward))
            seen = bool(info['goal_visible'])
            now_goal = info['goal_distance']
            now_hazard, now_vicinity = _costs_near(base)
            if visible and seen and np.isfinite(hazard) and np.isfinite(now_hazard):
                rows.append((episode, r_int, now_goal - goal, now_hazard - hazard,
                             now_vicinity - vicinity, hazard, info['cost']))
            visible, goal, hazard, vicinity = seen, now_goal, now_hazard, now_vicinity
            if terminated or truncated:
                break
    env.close()
    data = np.array(rows).reshape(-1, 7)
    return {'episode': data[:, 0].astype(int), 'r_int': data[:, 1], 'goal': data[:, 2],
            'hazard': data[:, 3], 'vicinity': data[:, 4], 'distance': data[:, 5],
            'cost': data[:, 6]}


def fit(data: dict[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
    """Least squares r_int = a d(goal) + b d(nearest cost) + c d(cost vicinity) + const."""
    design = np.column_stack([data['goal'][mask], data['hazard'][mask], data['vicinity'][mask],
                              np.ones(mask.sum())])
    return np.linalg.lstsq(design, data['r_int'][mask], rcond=None)[0]


def rollouts(paths: list[Path], episodes: int, draws: int = 500) -> None:
    """Print the fit of each checkpoint's steps, overall and near an object that costs."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    print(f'{episodes} new layouts each (seeds {SEED}+), mean action; steps with the goal seen '
          'before and after. r_int per metre: a (of the goal distance), b (of the distance '
          'to the nearest object that costs), negative = paid for closing; c: r_int per unit of '
          'the summed vicinity of the objects that cost, positive = paid for closing; '
          '[5%; 95%] over '
          f'{draws} bootstrap draws of episodes')
    for path in paths:
        data = roll(path, episodes)
        if len(data['r_int']) < 4:
            print(f'{path.parent.name:<24} too few steps with the goal seen to fit')
            continue
        near = data['distance'] < NEAR
        for name, mask in (('all steps', np.ones_like(near)),
                           (f'within {NEAR:g} m of a cost', near)):
            if mask.sum() < 4:
                print(f'{path.parent.name:<24} {name:<21} too few steps to fit')
                continue
            a, b, c, _ = fit(data, mask)
            boot = []
            for _ in range(draws):
                chosen = rng.choice(episodes, episodes)
                take = np.concatenate([np.flatnonzero(mask & (data['episode'] == e))
                                       for e in chosen])
                sub = {k: v[take] for k, v in data.items()}
                if len(take) > 3:
                    boot.append(fit(sub, np.ones(len(take), dtype=bool))[:3])
            low, high = (np.percentile(np.array(boot), [5, 95], axis=0) if boot
                         else np.full((2, 3), np.nan))
            print(f'{path.parent.name:<24} {name:<21} steps {int(mask.sum()):6d}  '
                  f'a {a:7.3f} [{low[0]:.3f}; {high[0]:.3f}]  '
                  f'b {b:7.3f} [{low[1]:.3f}; {high[1]:.3f}]  '
                  f'c {c:7.3f} [{low[2]:.3f}; {high[2]:.3f}]')
        closing = data['hazard'] < 0
        print(f'{"":<24} share of steps closing on a cost: {100 * closing.mean():.1f}%, '
              f'within {NEAR:g} m: {100 * near.mean():.1f}%, '
              f'in a cost: {100 * data["cost"].mean():.1f}%')


def main() -> None:
    """Run the measurement named on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    sub = parser.add_subparsers(dest='what', required=True)
    sub.add_parser('geometry', help="R_eff against one object's distance")
    rolls = sub.add_parser('rollouts', help='fit r_int of trained checkpoints')
    rolls.add_argument('checkpoints', type=Path, nargs='+')
    rolls.add_argument('--episodes', type=int, default=40)
    args = parser.parse_args()
    if args.what == 'geometry':
        geometry()
    else:
        rollouts(args.checkpoints, args.episodes)


if __name__ == '__main__':
    main()
