"""
What the goal's LiDAR fade does to r_int on fading1 when the robot stands still.

With ``fade_mode='lidar'`` (the variant grid_2M's fading1 runs trained on) the fade
scales the goal's LiDAR vicinities linearly to 0 over 150 steps, so the goal node's edge
weights shrink and R_eff(agent, goal) grows whatever the robot does; r_int =
-(R(t+1) - R(t)) then sums to R(0) - R(149) over the fade, and the loss of the goal at
the end of the fade adds -beta. This prints both per layout:

    .venv/bin/python results/fading_r_int.py --layouts 10
"""

import argparse

import gymnasium
import numpy as np

import reff_sim  # noqa: F401  (registers the envs)
from reff_sim.intrinsic_reward_wrapper import EffectiveResistanceRewardWrapper


def main() -> None:
    """Print the fade's r_int per layout and a summary."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--layouts', type=int, default=10)
    parser.add_argument('--alpha', type=float, default=10.0)
    args = parser.parse_args()
    fades, losses = [], []
    print(f'{"layout":>6} {"r_int sum, steps 1-149":>23} {"r_int at the loss":>18} '
          f'{"R_eff(0)":>9} {"R_eff(149)":>10}')
    for seed in range(args.layouts):
        # The setting these results came from: the LiDAR fade and the first-order robot
        # (the defaults fade the picture only and drive upstream's Point).
        env = EffectiveResistanceRewardWrapper(gymnasium.make(
            'reff/Fading1-v0', fade_mode='lidar', robot_model='first_order'))
        _, info = env.reset(seed=seed)
        start, total, loss, before = info['r_eff'], 0.0, 0.0, float('nan')
        for step in range(1, 201):
            _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
            if step < 150:
                total += info['r_int']
                before = info['r_eff']
            elif step == 150:
                loss = info['r_int']
        env.close()
        fades.append(total)
        losses.append(loss)
        print(f'{seed:6d} {total:23.3f} {loss:18.3f} {start:9.3f} {before:10.3f}')
    fades = np.array(fades)
    print(f'fade r_int: median {np.median(fades):.2f}, min {fades.min():.2f}; times alpha '
          f'{args.alpha:g}: median {args.alpha * np.median(fades):.1f}, worst '
          f'{args.alpha * fades.min():.1f} per episode, against a goal bonus of 10')


if __name__ == '__main__':
    main()
