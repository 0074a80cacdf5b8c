"""
MEGA's behaviour goals (Pitis et al. 2020, "Maximum Entropy Gain Exploration"), on PPO.

MEGA keeps the goals the agent has achieved (here the robot's (x, y) along its
rollouts), fits a Gaussian kernel density to them, and at the start of an
episode draws ``candidates`` achieved goals and pursues the least dense one, so
the frontier of what the agent can reach keeps growing. Off-policy MEGA then
relabels with hindsight; on PPO we cannot, so the episode pursues the behaviour
goal (the goal LiDAR shows it, reaching it earns the goal reward) for at most
``behaviour_steps`` steps and then the task goal for the rest. MEGA also drops
candidates whose goal-conditioned Q value says they cannot be reached; we have
no goal-conditioned Q, so we keep only candidates within ``max_goal_distance``
of the robot at the reset instead (inside the goal LiDAR's 3 m). Without it the
least dense goals were the robot's rare excursions far outside the arena: in a
navigation1 run not one of about 41 behaviour goals per update was reached in
28 updates.

GCPO's self-curriculum (:mod:`.gcpo`) uses the same source with whole-episode
goals.
"""

from dataclasses import dataclass

import numpy as np

from reff_policy.baselines.baseline_config import MEGAConfig
from reff_policy.baselines.transitions import Transitions

REFERENCE_SIZE = 2000
"""Achieved goals the density is fitted on (a random subset of the buffer)."""


@dataclass(frozen=True)
class BehaviourGoal:
    """A goal to pursue, and for how long."""

    position: np.ndarray
    reach_radius: float
    max_steps: int
    terminate: bool


def kernel_density(reference: np.ndarray, queries: np.ndarray, bandwidth: float) -> np.ndarray:
    """Return the Gaussian kernel density of ``reference`` (m, d) at ``queries`` (n, d).

    Both are standardised by the reference's mean and standard deviation first
    (MEGA's normalised goal space); the result is up to a constant factor.
    """
    reference, queries = np.asarray(reference, float), np.asarray(queries, float)
    if reference.ndim != 2 or queries.ndim != 2 or reference.shape[1] != queries.shape[1]:
        raise ValueError(f'reference and queries must be (m, d) and (n, d), got '
                         f'{reference.shape} and {queries.shape}')
    if len(reference) == 0:
        raise ValueError('the reference set is empty')
    if not bandwidth > 0:
        raise ValueError(f'bandwidth must be positive, got {bandwidth}')
    mean, scale = reference.mean(0), reference.std(0) + 1e-8
    a, b = (reference - mean) / scale, (queries - mean) / scale
    squared = ((b[:, None, :] - a[None, :, :]) ** 2).sum(-1)
    return np.exp(-0.5 * squared / bandwidth ** 2).mean(1)


def least_dense(candidates: np.ndarray, reference: np.ndarray, bandwidth: float) -> int:
    """Return the index of the candidate where the density of ``reference`` is lowest."""
    return int(np.argmin(kernel_density(reference, candidates, bandwidth)))


class AchievedGoalBuffer:
    """The most recent ``capacity`` achieved goals (a ring)."""

    def __init__(self, capacity: int, size: int = 2) -> None:
        """Allocate an empty buffer."""
        if capacity < 1:
            raise ValueError(f'capacity must be at least 1, got {capacity}')
        self.points = np.zeros((capacity, size))
        self.count = 0
        self.next = 0

    def __len__(self) -> int:
        """Return how many goals it holds."""
        return self.count

    def add(self, points: np.ndarray) -> None:
        """Append (n, size) goals, overwriting the oldest when full."""
        capacity = len(self.points)
        for point in np.asarray(points, float)[-capacity:]:
            self.points[self.next] = point
            self.next = (self.next + 1) % capacity
            self.count = min(self.count + 1, capacity)

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Return ``count`` goals drawn uniformly (with replacement)."""
        if self.count == 0:
            raise ValueError('the buffer is empty')
        return self.points[rng.integers(0, self.count, count)]


class DensityGoalSource:
    """At each reset, maybe a behaviour goal: the least dense of some achieved goals."""

    def __init__(self, config: MEGAConfig, seed: int, max_steps: int, terminate: bool,
                 probability: float) -> None:
        """Create the buffer; ``probability`` is the share of episodes given a goal."""
        self.config = config
        self.max_steps = max_steps
        self.terminate = terminate
        self.probability = probability
        self.buffer = AchievedGoalBuffer(config.buffer_size)
        self.rng = np.random.default_rng(seed + 7919)
        self.reference: np.ndarray | None = None
        self.chosen = 0

    def observe(self, batch: Transitions) -> None:
        """Add every ``keep_every``-th achieved position of the rollout and refit."""
        points = np.asarray(batch.next_positions)[::self.config.keep_every].reshape(-1, 2)
        self.buffer.add(points)
        if len(self.buffer) >= max(self.config.warmup, 1):
            self.reference = self.buffer.sample(min(REFERENCE_SIZE, len(self.buffer)), self.rng)

    def choose(self, position: np.ndarray) -> BehaviourGoal | None:
        """Return the behaviour goal of an episode starting at ``position`` (x, y), or None.

        None while warming up, on the episodes left to the task goal, or when no
        candidate is within ``max_goal_distance``.
        """
        if self.reference is None or self.rng.random() >= self.probability:
            return None
        candidates = self.buffer.sample(self.config.candidates, self.rng)
        near = np.linalg.norm(candidates - np.asarray(position, float), axis=1)
        candidates = candidates[near <= self.config.max_goal_distance]
        if len(candidates) == 0:
            return None
        goal = candidates[least_dense(candidates, self.reference, self.config.bandwidth)]
        self.chosen += 1
        return BehaviourGoal(goal.copy(), self.config.reach_radius, self.max_steps,
                             self.terminate)
