"""
reff_bag_evaluate: evaluate a recorded run offline, from a bag of ours or a real robot's.

From a stack bag (``reff/step`` records, ``reff/reward``, ``scan/<category>``):
per episode and overall success, timesteps, goal visibility % (the paper's
Table 5), cumulative r_int with median and 25th/75th percentile bands over time
(Figures 13-15), |kappa(t+1) - kappa(t)| with bands (Figures 16-18), the share
of steps where r_int < 0 while the robot still gets closer to the goal
(Table 4), R_eff, and the robot's trajectory. ``--rescore`` (implied by
``--tau``, ``--alpha`` or ``--beta``) recomputes the graph, R_eff, r_int and
kappa from the recorded scans, exactly as the reward node does, and compares
them with the recorded values. A real robot's bag (one LaserScan topic, no
step records) is scored with a fixed goal point, the whole bag as one episode.
Writes ``report.json``, ``report.md`` and PNG figures; a damaged bag is
evaluated from every intact chunk (damaged ones are skipped), the report says
how many chunks and messages were lost, and the command then exits 1.

This module is the command; the bag is read by :mod:`reff_bags.bag_traces`, its
figures computed by :mod:`reff_bags.bag_metrics` and written by
:mod:`reff_bags.bag_report`.
"""

import argparse
from pathlib import Path
import sys

from reff_bags.bag_metrics import evaluate_bag
from reff_bags.bag_report import markdown, write_report
from reff_reward.reward_settings import RewardSettings


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='reff_bag_evaluate', description=__doc__.strip().splitlines()[0].split(': ', 1)[1],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('bag', type=Path, help='bag folder or .mcap file')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='report folder (default: reports/<bag name>)')
    parser.add_argument('--rescore', action='store_true',
                        help='recompute R_eff, r_int and kappa from the recorded scans')
    parser.add_argument('--tau', type=float, default=None, help='re-score with this tau')
    parser.add_argument('--alpha', type=float, default=None, help='re-score with this alpha')
    parser.add_argument('--beta', type=float, default=None, help='re-score with this beta')
    parser.add_argument('--max-dist', type=float, default=0.0,
                        help="LiDAR range for re-scoring; 0: each scan's range_max")
    parser.add_argument('--scan-topic', default=None,
                        help="the LaserScan topic of a real robot's bag (default: the first)")
    parser.add_argument('--goal', type=float, nargs=2, default=(1.5, 0.0), metavar=('X', 'Y'),
                        help='goal point in the scan frame for a bag without a goal category')
    parser.add_argument('--max-steps', type=int, default=1000,
                        help='timesteps a failed episode counts as')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Evaluate a bag; 0 on success, 1 if the bag is damaged (readable part used), 2 if bad."""
    args = build_parser().parse_args(argv)
    try:
        given = {name: getattr(args, name) for name in ('tau', 'alpha', 'beta')
                 if getattr(args, name) is not None}
        # Settings given re-score the bag; a range alone only says how, should it re-score.
        report, series = evaluate_bag(
            args.bag, args.rescore or bool(given), RewardSettings(**given, max_dist=args.max_dist),
            args.scan_topic, tuple(args.goal), args.max_steps)
    except ValueError as error:
        print(f'reff_bag_evaluate: {error}', file=sys.stderr)
        return 2
    output = args.output or Path('reports') / args.bag.resolve().name
    written = write_report(report, series, output, figures=not args.no_figures)
    print(markdown(report).split('\n\n', 2)[2].split('\n\n')[0])
    if report.comparison:
        print('recomputed vs recorded: ' + ', '.join(
            f'{k} {v:.3g}' if isinstance(v, float) else f'{k} {v}'
            for k, v in report.comparison.items()))
    print(f'reff_bag_evaluate: wrote {", ".join(str(p) for p in written)}')
    if report.damage:
        print(f'reff_bag_evaluate: {report.damage}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
