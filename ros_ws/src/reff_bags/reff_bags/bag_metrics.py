"""
Run metrics: a recorded run's figures, from its step traces, recorded or re-scored.

Per episode and overall: success, timesteps (failures count as ``max_steps``),
goal visibility % (the paper's Table 5), R_eff, the cumulative r_int and
|kappa(t+1) - kappa(t)| with median and 25th/75th percentile bands over time
(Figures 13-15 and 16-18), and the share of steps where r_int < 0 while the robot
still got closer to the goal (Table 4). :func:`rescore` recomputes R_eff, r_int and
kappa from the recorded scans with the reward node's own code
(:class:`reff_reward.scan_set_reward.ScanSetReward`) and :func:`compare` measures
them against the recorded values. :func:`evaluate_bag` does it all for one bag.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from reff_bags.bag_reader import BagError, BagReader
from reff_bags.bag_traces import RunLoader, split_episodes, StepTrace
from reff_reward.reward_settings import RewardSettings
from reff_reward.scan_set_reward import ScanSetReward, ScanSetSettings

SCAN_RANGE = RewardSettings(max_dist=0.0)
"""The paper's tau, alpha and beta, each scan's range_max as the LiDAR range."""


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


def evaluate_bag(bag: Path, rescore_values: bool = False, reward: RewardSettings = SCAN_RANGE,
                 scan_topic: str | None = None, goal: tuple[float, float] = (1.5, 0.0),
                 max_steps: int = 1000, empty_ok: bool = False
                 ) -> tuple[RunReport, list[dict]]:
    """Evaluate one bag; return the report and each episode's series (for figures).

    ``reward`` (tau, alpha, beta, max_dist; max_dist 0: each scan's range_max) is what
    re-scoring uses: always for a bag of scans alone, for a stack's bag with
    ``rescore_values`` (else its recorded values are reported). A bag with neither step records
    nor scans is an error, unless ``empty_ok`` (a run stopped before its recorder heard
    anything): then the report is of a stack run with no episodes.
    """
    reader = BagReader(bag)
    loader = RunLoader(reader, scan_topic)
    empty = loader.step_topic is None and not loader.scan_topics
    if empty and not empty_ok:
        raise BagError(f'{bag} has neither reff/step records nor a LaserScan topic')
    stack = loader.step_topic is not None or empty
    rescore_values = rescore_values or not stack
    max_dist = reward.max_dist
    settings = ScanSetSettings(
        categories=loader.categories,
        goal_category='goal' if stack and 'goal' in loader.categories else '',
        tau=reward.tau, alpha=reward.alpha, beta=reward.beta, max_dist=max_dist)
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
