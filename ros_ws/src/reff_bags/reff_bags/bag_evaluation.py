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
"""

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import sys

import numpy as np

from reff_bags.bag_reader import BagError, BagReader, MessageDecoder
from reff_bags.mcap_scan import plural
from reff_reward.conversions import read_record, time_to_ns
from reff_reward.scan_set_reward import ScanReading, ScanSetReward, ScanSetSettings

LASER_SCAN = 'sensor_msgs/msg/LaserScan'
STEP_TOPIC = 'reff/step'
REWARD_TOPIC = 'reff/reward'
EPISODE_TOPIC = 'reff/episode'


@dataclass
class StepTrace:
    """Everything known at one stamp of a run."""

    stamp_ns: int
    episode: int | None = None
    step: int | None = None
    """None on a stamp with no step record (a real robot's bag)."""
    episode_start: bool = False
    r_ext: float = 0.0
    success: bool = False
    terminated: bool = False
    truncated: bool = False
    goal_distance: float = math.nan
    goal_visible: bool | None = None
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan
    r_eff: float = math.nan
    r_int: float = math.nan
    kappa: float = math.nan
    rescored: tuple[float, float, float, bool] | None = None
    """(R_eff, r_int, kappa, goal visible) recomputed from the scans."""


@dataclass
class EpisodeSummary:
    """One episode's figures."""

    episode: int
    steps: int
    complete: bool
    success: bool
    return_ext: float
    goal_visible_percent: float
    r_eff_median: float
    cumulative_r_int: float
    kappa_change_median: float
    negative_r_int_closer: int
    """Steps where r_int < 0 while the goal distance shrank (Table 4's J_neg)."""


@dataclass
class RunReport:
    """The whole evaluation, as written to report.json."""

    bag: str
    source: str
    """'stack' (step records) or 'scans' (a real robot's LaserScan and a goal point)."""
    values: str
    """'recorded' or 'rescored': where R_eff, r_int and kappa come from."""
    settings: dict
    episodes: list[EpisodeSummary]
    overall: dict
    bands: dict = field(default_factory=dict)
    comparison: dict | None = None
    damage: str | None = None
    lost_chunks: int = 0
    lost_messages: int = 0
    """Messages of the damaged chunks skipped (known counts; ``damage`` says if some are not)."""


def _percentiles(values: list[float]) -> dict:
    if not values:
        return {'median': None, 'p25': None, 'p75': None}
    p25, median, p75 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return {'median': float(median), 'p25': float(p25), 'p75': float(p75)}


class RunLoader:
    """Reads a bag into :class:`StepTrace` rows (and the scans, when re-scoring)."""

    def __init__(self, reader: BagReader, scan_topic: str | None) -> None:
        """Pick the topics: step records, rewards and LaserScans."""
        self.reader = reader
        topics = reader.learn_topics()
        self.step_topic = next((t for t in topics if t.endswith(STEP_TOPIC)), None)
        self.reward_topic = next((t for t in topics if t.endswith(REWARD_TOPIC)), None)
        scans = sorted(t for t, info in topics.items() if info.type_name == LASER_SCAN)
        if scan_topic is not None:
            if scan_topic not in scans:
                raise ValueError(f'{scan_topic} is not a LaserScan topic of the bag; it has '
                                 f'{", ".join(scans) or "none"}')
            scans = [scan_topic]
        if self.step_topic is None:
            scans = scans[:1]
        self.scan_topics = scans
        self.categories = tuple(t.rsplit('/', 1)[-1] if '/scan/' in f'/{t}' else 'obstacles'
                                for t in scans)

    def load(self, with_scans: bool) -> tuple[dict[int, StepTrace], dict[int, dict]]:
        """Return the rows by stamp and, with ``with_scans``, the scans by stamp."""
        decoder = MessageDecoder(self.reader)
        wanted = {t for t in (self.step_topic, self.reward_topic) if t}
        if with_scans or self.step_topic is None:
            wanted.update(self.scan_topics)
        category_of = {t: i for i, t in enumerate(self.scan_topics)}
        rows: dict[int, StepTrace] = {}
        scans: dict[int, dict] = {}
        for message in self.reader.messages(wanted):
            decoded = decoder.decode(message)
            stamp = time_to_ns(decoded.header.stamp)
            if message.topic == self.step_topic:
                record = read_record(decoded)
                row = rows.setdefault(stamp, StepTrace(stamp))
                for key in ('episode', 'step', 'episode_start', 'r_ext', 'success',
                            'terminated', 'truncated', 'goal_distance', 'goal_visible', 'x',
                            'y', 'yaw'):
                    if key in record:
                        setattr(row, key, record[key])
            elif message.topic == self.reward_topic:
                row = rows.setdefault(stamp, StepTrace(stamp))
                row.r_eff, row.r_int, row.kappa = (decoded.vector.x, decoded.vector.y,
                                                   decoded.vector.z)
            else:
                scans.setdefault(stamp, {})[category_of[message.topic]] = ScanReading.of(decoded)
        return rows, scans


def rescore(rows: dict[int, StepTrace], scans: dict[int, dict], settings: ScanSetSettings,
            goal_point: tuple[float, float] | None, stack: bool) -> int:
    """Recompute R_eff, r_int and kappa from the scans into ``row.rescored``; return count."""
    reward = ScanSetReward(settings)
    count = 0
    first = True
    for stamp in sorted(scans):
        readings = scans[stamp]
        if len(readings) < len(settings.categories):
            continue
        row = rows.get(stamp)
        if stack and (row is None or row.step is None):
            continue
        if row is None:
            row = rows[stamp] = StepTrace(stamp)
        if not stack:
            row.episode_start = first  # the whole bag is one episode
        start = row.episode_start
        try:
            result = reward.evaluate([readings[c] for c in range(len(settings.categories))],
                                     start, goal_point)
        except ValueError:
            continue  # a malformed set: the reward node drops it too
        first = False
        metrics = result.metrics
        row.rescored = (float(metrics.resistance[0]), result.intrinsic,
                        float(metrics.kappa[0]), bool(metrics.goal_visible[0]))
        count += 1
    return count


def compare(rows: list[StepTrace]) -> dict:
    """Return how far the recomputed values are from the recorded ones."""
    pairs = [r for r in rows if r.rescored is not None and not math.isnan(r.r_int)]
    if not pairs:
        return {'compared_steps': 0}
    recorded = np.array([(r.r_eff, r.r_int, r.kappa) for r in pairs])
    computed = np.array([r.rescored[:3] for r in pairs])
    both = np.isfinite(recorded[:, 0]) & np.isfinite(computed[:, 0])
    return {
        'compared_steps': len(pairs),
        'r_eff_max_abs_difference': float(np.max(np.abs(recorded[both, 0] - computed[both, 0]),
                                                 initial=0.0)),
        'r_eff_finiteness_mismatches': int(np.sum(np.isfinite(recorded[:, 0])
                                                  != np.isfinite(computed[:, 0]))),
        'r_int_max_abs_difference': float(np.max(np.abs(recorded[:, 1] - computed[:, 1]))),
        'kappa_max_abs_difference': float(np.max(np.abs(recorded[:, 2] - computed[:, 2]))),
        'recorded_cumulative_r_int': float(recorded[:, 1].sum()),
        'rescored_cumulative_r_int': float(computed[:, 1].sum()),
    }


def _values(row: StepTrace, use_rescored: bool) -> tuple[float, float, float, bool | None]:
    if use_rescored:
        if row.rescored is None:
            return math.nan, math.nan, math.nan, None
        return row.rescored
    return row.r_eff, row.r_int, row.kappa, row.goal_visible


def split_episodes(rows: list[StepTrace], stack: bool) -> list[list[StepTrace]]:
    """Group rows (in stamp order) into episodes: by record in a stack bag, else one."""
    if not stack:
        return [rows] if rows else []
    episodes: dict[int, list[StepTrace]] = {}
    for row in rows:
        if row.step is not None:
            episodes.setdefault(row.episode, []).append(row)
    return [episodes[k] for k in sorted(episodes)]


def summarise(episode: list[StepTrace], use_rescored: bool) -> tuple[EpisodeSummary, dict]:
    """Return one episode's summary and its per-step series."""
    values = [_values(r, use_rescored) for r in episode]
    resistance = np.array([v[0] for v in values])
    intrinsic = np.array([v[1] for v in values])
    kappa = np.array([v[2] for v in values])
    visible = [v[3] if v[3] is not None else r.goal_visible for v, r in zip(values, episode)]
    seen = [bool(v) for v in visible if v is not None]
    moved = episode[1:] if episode[0].episode_start else episode
    distance = np.array([r.goal_distance for r in episode])
    closer = np.diff(distance) < 0
    negative = intrinsic[1:] < 0
    cumulative = np.nancumsum(np.nan_to_num(intrinsic[1:], nan=0.0))
    kappa_change = np.abs(np.diff(kappa))
    last = episode[-1]
    finite = resistance[np.isfinite(resistance)]
    summary = EpisodeSummary(
        episode=int(last.episode or 0), steps=len(moved),
        complete=bool(last.terminated or last.truncated),
        success=bool(any(r.success for r in episode)),
        return_ext=float(sum(r.r_ext for r in moved)),
        goal_visible_percent=100.0 * float(np.mean(seen)) if seen else math.nan,
        r_eff_median=float(np.median(finite)) if finite.size else math.inf,
        cumulative_r_int=float(cumulative[-1]) if cumulative.size else 0.0,
        kappa_change_median=(float(np.nanmedian(kappa_change))
                             if np.isfinite(kappa_change).any() else math.nan),
        negative_r_int_closer=int(np.sum(negative & closer)))
    series = {'cumulative_r_int': cumulative, 'kappa_change': kappa_change,
              'r_eff': resistance, 'x': np.array([r.x for r in episode]),
              'y': np.array([r.y for r in episode])}
    return summary, series


def bands(series: list[np.ndarray]) -> dict:
    """Return the median and 25th/75th percentiles over episodes at each time step."""
    length = max((s.size for s in series), default=0)
    median, p25, p75 = [], [], []
    for t in range(length):
        column = [s[t] for s in series if s.size > t and np.isfinite(s[t])]
        if not column:
            median.append(None), p25.append(None), p75.append(None)
            continue
        low, mid, high = np.percentile(column, [25, 50, 75])
        median.append(float(mid)), p25.append(float(low)), p75.append(float(high))
    return {'median': median, 'p25': p25, 'p75': p75}


def evaluate_bag(bag: Path, rescore_values: bool = False, tau: float | None = None,
                 alpha: float | None = None, beta: float | None = None,
                 max_dist: float = 0.0, scan_topic: str | None = None,
                 goal: tuple[float, float] = (1.5, 0.0), max_steps: int = 1000,
                 empty_ok: bool = False) -> tuple[RunReport, list[dict]]:
    """Evaluate one bag; return the report and each episode's series (for figures).

    A bag with neither step records nor scans is an error, unless ``empty_ok`` (a run stopped
    before its recorder heard anything): then the report is of a stack run with no episodes.
    """
    reader = BagReader(bag)
    loader = RunLoader(reader, scan_topic)
    empty = loader.step_topic is None and not loader.scan_topics
    if empty and not empty_ok:
        raise BagError(f'{bag} has neither reff/step records nor a LaserScan topic')
    stack = loader.step_topic is not None or empty
    rescore_values = rescore_values or not stack or any(
        v is not None for v in (tau, alpha, beta))
    settings = ScanSetSettings(
        categories=loader.categories,
        goal_category='goal' if stack and 'goal' in loader.categories else '',
        tau=0.1 if tau is None else tau, alpha=10.0 if alpha is None else alpha,
        beta=5.0 if beta is None else beta, max_dist=max_dist)
    rows_by_stamp, scans = loader.load(with_scans=rescore_values)
    if rescore_values:
        rescore(rows_by_stamp, scans, settings, None if settings.goal_category else goal, stack)
    rows = [rows_by_stamp[s] for s in sorted(rows_by_stamp)]
    if not stack:
        rows = [r for r in rows if r.rescored is not None]
    episodes = split_episodes(rows, stack)
    summaries, series = [], []
    for episode in episodes:
        summary, values = summarise(episode, rescore_values)
        summaries.append(summary)
        series.append(values)
    complete = [s for s in summaries if s.complete]
    timesteps = [s.steps if s.success else max_steps for s in complete]
    total_steps = sum(s.steps for s in summaries)
    negative = sum(s.negative_r_int_closer for s in summaries)
    all_visible = [s.goal_visible_percent * s.steps for s in summaries
                   if not math.isnan(s.goal_visible_percent)]
    overall = {
        'episodes': len(summaries), 'complete_episodes': len(complete),
        'success_percent': (100.0 * sum(s.success for s in complete) / len(complete)
                            if complete else None),
        'timesteps': _percentiles(timesteps),
        'goal_visible_percent': (sum(all_visible) / total_steps if total_steps else None),
        'r_eff_median': _percentiles([s.r_eff_median for s in summaries
                                      if math.isfinite(s.r_eff_median)])['median'],
        'cumulative_r_int': _percentiles([s.cumulative_r_int for s in summaries]),
        'kappa_change': _percentiles([s.kappa_change_median for s in summaries
                                      if not math.isnan(s.kappa_change_median)]),
        'steps': total_steps,
        'negative_r_int_closer': negative if stack else None,
        'negative_r_int_closer_ratio': negative / total_steps if stack and total_steps else None,
    }
    report = RunReport(
        bag=str(bag), source='stack' if stack else 'scans',
        values='rescored' if rescore_values else 'recorded',
        settings={'categories': list(settings.categories), 'tau': settings.tau,
                  'alpha': settings.alpha, 'beta': settings.beta, 'max_dist': max_dist,
                  'scan_topics': loader.scan_topics, 'max_steps': max_steps,
                  'goal_point': None if settings.goal_category else list(goal)},
        episodes=summaries, overall=overall,
        bands={'cumulative_r_int': bands([s['cumulative_r_int'] for s in series]),
               'kappa_change': bands([s['kappa_change'] for s in series])},
        comparison=compare(rows) if stack and rescore_values else None,
        damage=reader.damage, lost_chunks=reader.chunks_lost, lost_messages=reader.messages_lost)
    return report, series


def _number(value: object, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    return str(value)


def markdown(report: RunReport) -> str:
    """Return the report as a Markdown document."""
    overall = report.overall
    steps = overall['timesteps']
    lines = [
        f'# Evaluation of `{report.bag}`', '',
        f'Source: {report.source}; R_eff, r_int and kappa {report.values} '
        f'(tau {report.settings["tau"]}, alpha {report.settings["alpha"]}, '
        f'beta {report.settings["beta"]}).', '',
        '| episodes (complete) | success % | median timesteps (p25; p75) | goal visible % '
        '| R_eff median | cumulative r_int median | median abs kappa change '
        '| r_int < 0 while closer (Table 4) |',
        '|---|---|---|---|---|---|---|---|',
        f'| {overall["episodes"]} ({overall["complete_episodes"]}) '
        f'| {_number(overall["success_percent"], 1)} '
        f'| {_number(steps["median"], 0)} ({_number(steps["p25"], 0)}; '
        f'{_number(steps["p75"], 0)}) | {_number(overall["goal_visible_percent"], 1)} '
        f'| {_number(overall["r_eff_median"])} | {_number(overall["cumulative_r_int"]["median"])} '
        f'| {_number(overall["kappa_change"]["median"], 4)} '
        f'| {_number(overall["negative_r_int_closer_ratio"], 4)} |', '',
        '| episode | steps | complete | success | return | goal visible % | R_eff median '
        '| cumulative r_int | median abs kappa change | r_int < 0 while closer |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for e in report.episodes:
        lines.append(f'| {e.episode} | {e.steps} | {e.complete} | {e.success} '
                     f'| {_number(e.return_ext)} | {_number(e.goal_visible_percent, 1)} '
                     f'| {_number(e.r_eff_median)} | {_number(e.cumulative_r_int)} '
                     f'| {_number(e.kappa_change_median, 4)} | {e.negative_r_int_closer} |')
    if report.comparison:
        lines += ['', 'Recomputed against recorded values: ' + ', '.join(
            f'{k} {_number(v, 9) if isinstance(v, float) else v}'
            for k, v in report.comparison.items())]
    if report.damage:
        lines += ['', f'**The bag is damaged**: {report.damage}. Figures cover every intact '
                      f'chunk; skipped: {plural(report.lost_chunks, "chunk")} '
                      f'({plural(report.lost_messages, "message")}).']
    lines += ['', 'Figures: `cumulative_r_int.png`, `kappa_change.png`, `r_eff.png`, '
                  '`trajectories.png`.']
    return '\n'.join(lines) + '\n'


def write_figures(report: RunReport, series: list[dict], output: Path) -> list[Path]:
    """Write the band plots, R_eff traces and trajectories as PNG files."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written = []
    for key, title, label in (
            ('cumulative_r_int', 'Cumulative r_int over episodes', 'cumulative r_int'),
            ('kappa_change', '|kappa(t+1) - kappa(t)| over episodes', '|delta kappa|')):
        band = report.bands[key]
        figure, axes = plt.subplots(figsize=(6, 3.5))
        t = np.arange(1, len(band['median']) + 1)
        as_array = {k: np.array([np.nan if v is None else v for v in band[k]]) for k in band}
        axes.plot(t, as_array['median'], color='tab:blue', label='median')
        axes.fill_between(t, as_array['p25'], as_array['p75'], color='tab:blue', alpha=0.25,
                          label='25th-75th percentile')
        axes.set(xlabel='timestep', ylabel=label, title=title)
        axes.legend(loc='best')
        figure.tight_layout()
        path = output / f'{key}.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    figure, axes = plt.subplots(figsize=(6, 3.5))
    for summary, values in zip(report.episodes, series):
        axes.plot(np.where(np.isfinite(values['r_eff']), values['r_eff'], np.nan), lw=0.8,
                  label=f'episode {summary.episode}' if len(series) <= 8 else None)
    axes.set(xlabel='timestep', ylabel='R_eff (agent, goal)', title='Effective resistance')
    if len(series) <= 8 and series:
        axes.legend(loc='best', fontsize=7)
    figure.tight_layout()
    written.append(output / 'r_eff.png')
    figure.savefig(written[-1], dpi=110)
    plt.close(figure)
    figure, axes = plt.subplots(figsize=(5, 5))
    drawn = False
    for summary, values in zip(report.episodes, series):
        if not np.isfinite(values['x']).any():
            continue
        drawn = True
        color = ('tab:green' if summary.success else 'tab:red' if summary.complete
                 else 'tab:gray')
        axes.plot(values['x'], values['y'], color=color, lw=1.0)
        axes.plot(values['x'][0], values['y'][0], 'o', color=color, ms=4)
        axes.plot(values['x'][-1], values['y'][-1], '*' if summary.success else 'x',
                  color=color, ms=8)
    axes.set(xlabel='x [m]', ylabel='y [m]', aspect='equal',
             title='Trajectories (green: goal reached, red: failed, grey: unfinished)' if drawn
             else 'No trajectory recorded')
    figure.tight_layout()
    written.append(output / 'trajectories.png')
    figure.savefig(written[-1], dpi=110)
    plt.close(figure)
    return written


def _json_ready(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ('inf' if value > 0 else '-inf')
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def write_report(report: RunReport, series: list[dict], output: Path,
                 figures: bool = True) -> list[Path]:
    """Write report.json, report.md and (optionally) the figures into ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    document = asdict(report)
    (output / 'report.json').write_text(json.dumps(_json_ready(document), indent=1) + '\n')
    (output / 'report.md').write_text(markdown(report))
    written = [output / 'report.json', output / 'report.md']
    if figures:
        written += write_figures(report, series, output)
    return written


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
        report, series = evaluate_bag(args.bag, args.rescore, args.tau, args.alpha, args.beta,
                                      args.max_dist, args.scan_topic, tuple(args.goal),
                                      args.max_steps)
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
