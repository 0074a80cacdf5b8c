"""
ScanSetReward: the reward of one robot from one set of per-category LaserScans.

This is what the reward node computes for each stamp, kept free of ROS so that
offline tools (``reff_bag_evaluate`` re-scoring a bag) compute exactly the same
values from recorded scans: the scans' ranges become vicinities (REP 117 and the
0.0 readings of real drivers handled by :mod:`reff_reward.scan_model`; negative
angle increments and, with ``max_dist``, ``range_max = inf`` are legal), the goal
comes from the goal category or from a goal point in the scan frame (the reward
node turns a world-frame goal into it, :mod:`reff_reward.goal_frames`), and
:class:`EffectiveResistanceReward` gives R_eff, r_int and kappa. The reward is
rebuilt, and r_int restarts, whenever the scan geometry changes.
"""

from dataclasses import dataclass
import math

import numpy as np

from reff_reward.effective_resistance_reward import (
    EffectiveResistanceReward, GraphMetrics, RewardConfig)
from reff_reward.reward_settings import DEFAULTS, RewardSettings
from reff_reward.scan_model import (
    beam_bearings, is_full_circle, ranges_to_vicinity, scan_to_vicinity, vicinity_from_distance)


@dataclass(frozen=True)
class ScanReading:
    """The parts of a sensor_msgs/LaserScan the reward uses."""

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float

    @classmethod
    def of(cls, scan: object) -> 'ScanReading':
        """Return the reading of any LaserScan-like object (rclpy or a decoded bag message)."""
        return cls(np.asarray(scan.ranges, dtype=np.float64), float(scan.angle_min),
                   float(scan.angle_increment), float(scan.range_min), float(scan.range_max))


@dataclass(frozen=True)
class ScanSetSettings:
    """What the reward node's parameters say about the reward."""

    categories: tuple[str, ...]
    goal_category: str = 'goal'
    """'' when the goal comes from a goal point instead of a LiDAR category."""
    tau: float = DEFAULTS.tau
    alpha: float = DEFAULTS.alpha
    beta: float = DEFAULTS.beta
    max_dist: float = 0.0
    """Distance where a vicinity reaches 0; 0 means each scan's range_max."""
    num_bins: int = 0
    """Max-pool the beams into this many bins; 0 keeps every beam."""
    compute_kappa: bool = True
    zero_is_invalid: bool = True
    """0.0 readings are invalid (no return) even when a scan's range_min is 0."""

    def reward_config(self, max_dist: float = DEFAULTS.max_dist,
                      wrap: bool = False) -> RewardConfig:
        """Return the core's configuration (ValueError on a bad combination)."""
        settings = RewardSettings(self.tau, self.alpha, self.beta, max_dist)
        return RewardConfig(
            categories=tuple(self.categories), goal_category=self.goal_category or None,
            graph=settings.graph(wrap), weights=settings.weights(),
            compute_kappa=self.compute_kappa)


@dataclass(frozen=True)
class ScanSetResult:
    """The reward of one set of scans."""

    metrics: GraphMetrics
    intrinsic: float
    invalid_readings: int


class ScanSetReward:
    """Turns successive sets of scans (one per category) into R_eff, r_int and kappa."""

    def __init__(self, settings: ScanSetSettings) -> None:
        """Check the settings (ValueError if they do not make a reward)."""
        settings.reward_config()
        self.settings = settings
        self._reward: EffectiveResistanceReward | None = None
        self._geometry: tuple | None = None

    def evaluate(self, scans: list[ScanReading], start: bool,
                 goal_point: tuple[float, float] | None = None,
                 keep_graphs: bool = False) -> ScanSetResult:
        """Return the reward of one set of scans, in ``categories`` order.

        ``start`` marks the first observation of an episode (r_int is 0 there);
        ``goal_point`` is the goal (x, y) in the scan frame when there is no goal
        category, or None when it is unknown. ValueError if the scans of the set
        disagree in beam count or angles.
        """
        settings = self.settings
        if len(scans) != len(settings.categories):
            raise ValueError(f'expected {len(settings.categories)} scans (one per category), '
                             f'got {len(scans)}')
        geometry = {(s.ranges.size, s.angle_min, s.angle_increment) for s in scans}
        if len(geometry) != 1:
            raise ValueError('scans of one stamp differ in beam count or angles')
        first = scans[0]
        max_dist = settings.max_dist or first.range_max
        if not math.isfinite(max_dist):
            raise ValueError(f'range_max {first.range_max} is not finite and max_dist is 0: '
                             'set max_dist')
        if settings.num_bins == 0 and len({(s.range_min, s.range_max) for s in scans}) == 1:
            # One call for every category when the scans share their geometry (the usual case).
            stacked = np.stack([s.ranges for s in scans])
            values, invalid, _ = ranges_to_vicinity(stacked, first.range_min, first.range_max,
                                                    max_dist, settings.zero_is_invalid)
            bearings = beam_bearings(first.ranges.size, first.angle_min, first.angle_increment)
            full_circle = is_full_circle(first.ranges.size, first.angle_increment)
        else:
            sensed = [scan_to_vicinity(s.ranges, s.angle_min, s.angle_increment, s.range_min,
                                       s.range_max, max_dist, settings.num_bins or None,
                                       settings.zero_is_invalid)
                      for s in scans]
            values = np.stack([v.values for v in sensed])
            invalid = sum(v.invalid_count for v in sensed)
            bearings, full_circle = sensed[0].bearings, sensed[0].full_circle
        key = (geometry.pop(), max_dist)
        if self._reward is None or key != self._geometry:
            self._reward = EffectiveResistanceReward(
                settings.reward_config(max_dist, full_circle), 1, bearings=bearings)
            self._geometry = key
            start = True
        vicinity = values[None]
        override = None
        if not settings.goal_category:
            override = np.zeros((1, 2))
            if goal_point is not None:
                x, y = goal_point
                override[0] = (float(vicinity_from_distance(math.hypot(x, y), max_dist)),
                               math.atan2(y, x))
        if start:
            metrics = self._reward.reset(vicinity, goal_override=override,
                                         keep_graphs=keep_graphs)
            intrinsic = 0.0
        else:
            step = self._reward.step(vicinity, goal_override=override, keep_graphs=keep_graphs)
            metrics, intrinsic = step.metrics, float(step.intrinsic[0])
        return ScanSetResult(metrics, intrinsic, int(invalid))
