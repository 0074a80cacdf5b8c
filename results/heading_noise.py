"""
How much of R_eff is heading: turning on the spot against approaching the goal, aliased or not.

The paper assumes (A.5.1) that neighbouring readings of one object differ by much less
than tau, so that one object is one node. Upstream's pseudo-LiDAR aliases each object
into up to three bins ((1 - a) s, s, a s, with a the bearing's fraction across its bin), so
at tau = 0.1 an object is one to three nodes depending on the heading alone. For each of
``--layouts`` navigation1 layouts (the robot where the layout puts it) this computes, from
the pseudo-LiDAR with and without aliasing:

* turning: the range (max - min) of R_eff over ``--headings`` headings on the spot,
  over the layouts where the goal is on the LiDAR at every heading;
* approaching: R_eff facing the goal at the start minus R_eff facing it 0.3 m from it
  (the straight line between; other objects stay where they are).

It prints the medians over layouts, e.g.

    .venv/bin/python results/heading_noise.py --layouts 40
"""

import argparse
import math

import numpy as np

from reff_reward.intrinsic_reward import RewardWeights
from reff_sim.intrinsic_reward_wrapper import reward_for
from reff_sim.lidar import pseudo_lidar
from reff_sim.point_env import PointTaskEnv


def resistance(env: PointTaskEnv, core, x: float, y: float, yaw: float, alias: bool) -> float:
    """Return R_eff of the pseudo-LiDAR seen from (x, y, yaw)."""
    vicinity = np.zeros((len(env.categories), env.num_bins))
    pseudo_lidar(x, y, yaw, env._positions, env._lidar_category, env.num_bins, env.max_dist,
                 alias, vicinity)
    return float(core.evaluate(vicinity[None]).resistance[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--task', default='navigation')
    parser.add_argument('--level', type=int, default=1)
    parser.add_argument('--layouts', type=int, default=40)
    parser.add_argument('--headings', type=int, default=64)
    parser.add_argument('--first-seed', type=int, default=0)
    args = parser.parse_args()
    env = PointTaskEnv(args.task, args.level)
    core = reward_for(env.categories, env.bearings, env.max_dist, 1, RewardWeights(), 0.1, False)
    turning = {True: [], False: []}
    approach = {True: [], False: []}
    for seed in range(args.first_seed, args.first_seed + args.layouts):
        env.reset(seed=seed)
        x, y = env.robot.x, env.robot.y
        gx, gy = env._positions[-1]
        distance = math.hypot(gx - x, gy - y)
        facing = math.atan2(gy - y, gx - x)
        for alias in (True, False):
            values = [resistance(env, core, x, y, 2 * math.pi * h / args.headings, alias)
                      for h in range(args.headings)]
            if all(math.isfinite(v) for v in values):
                turning[alias].append(max(values) - min(values))
            if distance > 0.3:
                near = 0.3 / distance
                start = resistance(env, core, x, y, facing, alias)
                end = resistance(env, core, gx - near * (gx - x), gy - near * (gy - y), facing,
                                 alias)
                if math.isfinite(start) and math.isfinite(end):
                    approach[alias].append(start - end)
    env.close()
    print(f'{args.task}{args.level}, {args.layouts} layouts from seed {args.first_seed}, '
          f'{args.headings} headings')
    print('LiDAR       turning on the spot (layouts)   approaching to 0.3 m (layouts)')
    for alias, name in ((True, 'aliased'), (False, 'un-aliased')):
        print(f'{name:11s} {np.median(turning[alias]):8.3f} ({len(turning[alias]):3d})'
              f'                  {np.median(approach[alias]):8.3f} ({len(approach[alias]):3d})')


if __name__ == '__main__':
    main()
