"""
The intrinsic reward of section 3.2 and the total reward of eq. 1.

With ``1_goal(t)`` the goal's visibility and ``R(t)`` = R_eff(agent, goal; G_t):

* visible at t and t+1: ``r_int(t) = -(R(t+1) - R(t))``;
* visible at t, lost at t+1: ``r_int(t) = -beta``;
* hidden at t, recovered at t+1: ``r_int(t) = +beta``;
* otherwise 0.

``r_total = r_ext + alpha * r_int`` (eq. 1). As eq. 1 reads, alpha scales all of
r_int, the +-beta cases included, so a goal loss costs ``alpha * beta`` = 50 with
the paper's defaults (Table 3: alpha = 10, beta = 5).

:class:`IntrinsicRewardTracker` keeps the previous R_eff and visibility of each
of many environments. The first step of an episode has no previous graph: the
tracker is primed with the episode's first observation, so r_int(0) compares
step 1 with step 0 and nothing is carried over from the previous episode.
"""

from dataclasses import dataclass
import math

import numba
import numpy as np

DEFAULT_ALPHA = 10.0
"""Weight of r_int in r_total (Table 3)."""
DEFAULT_BETA = 5.0
"""Goal loss penalty and recovery bonus (Table 3)."""


@dataclass(frozen=True)
class RewardWeights:
    """The paper's alpha and beta."""

    alpha: float = DEFAULT_ALPHA
    """Weight of r_int in r_total = r_ext + alpha * r_int."""
    beta: float = DEFAULT_BETA
    """Magnitude of r_int when the goal is lost (-beta) or recovered (+beta)."""

    def __post_init__(self) -> None:
        for name in ('alpha', 'beta'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')


@numba.njit(cache=True)
def _intrinsic_reward(before, after, visible_before, visible_after, beta, primed,  # noqa
                      out):
    """Apply the four cases of section 3.2 element by element; 0 where not primed."""
    for e in range(out.shape[0]):
        reward = 0.0
        if not primed[e]:
            reward = 0.0
        elif visible_before[e] and visible_after[e]:
            reward = before[e] - after[e]
        elif visible_before[e]:
            reward = -beta
        elif visible_after[e]:
            reward = beta
        # Graphs built by Algorithm 1 are connected, so R_eff is finite whenever the
        # goal is visible; this guard keeps that promise for hand-made inputs too.
        out[e] = reward if math.isfinite(reward) else 0.0


PREVIOUS_RESISTANCE, PREVIOUS_VISIBLE, PRIMED = range(3)
"""Rows of the tracker state: previous R_eff, previous visibility (0/1), primed (0/1)."""


@numba.njit(cache=True)
def advance_intrinsic_reward(state, resistance, visible, beta, out):  # noqa: ANN001
    """Write r_int for the new graphs into ``out`` and make them the previous ones.

    ``state`` is the tracker's (3, E) float array, updated in place.
    """
    for e in range(out.shape[0]):
        _intrinsic_reward(state[0, e:e + 1], resistance[e:e + 1], state[1, e:e + 1] > 0.0,
                          visible[e:e + 1], beta, state[2, e:e + 1] > 0.0, out[e:e + 1])
        state[0, e] = resistance[e]
        state[1, e] = 1.0 if visible[e] else 0.0
        state[2, e] = 1.0


def intrinsic_reward(resistance_before: np.ndarray, resistance_after: np.ndarray,
                     visible_before: np.ndarray, visible_after: np.ndarray,
                     beta: float = DEFAULT_BETA) -> np.ndarray:
    """Return r_int for each environment from two consecutive graphs (section 3.2).

    Resistances where the goal is not visible are ignored (they may be inf).
    """
    before = np.ascontiguousarray(resistance_before, dtype=np.float64).reshape(-1)
    after = np.ascontiguousarray(resistance_after, dtype=np.float64).reshape(-1)
    out = np.empty(before.shape[0])
    _intrinsic_reward(before, after, np.asarray(visible_before, dtype=bool).reshape(-1),
                      np.asarray(visible_after, dtype=bool).reshape(-1), float(beta),
                      np.ones(out.shape[0], dtype=bool), out)
    return out


def total_reward(extrinsic: np.ndarray, intrinsic: np.ndarray,
                 alpha: float = DEFAULT_ALPHA) -> np.ndarray:
    """Return ``r_ext + alpha * r_int`` (eq. 1)."""
    return np.asarray(extrinsic, dtype=np.float64) + alpha * np.asarray(intrinsic)


class IntrinsicRewardTracker:
    """The r_int state machine for ``num_envs`` environments, reset one by one."""

    def __init__(self, num_envs: int, beta: float = DEFAULT_BETA) -> None:
        """Track ``num_envs`` environments with goal loss penalty ``beta``."""
        if num_envs < 1:
            raise ValueError(f'num_envs must be at least 1, got {num_envs}')
        RewardWeights(beta=beta)
        self.beta = float(beta)
        # Per environment: the previous R_eff, its visibility and whether an episode
        # has started, as rows of one float array that compiled callers update.
        self.state = np.zeros((3, num_envs))
        self.state[PREVIOUS_RESISTANCE] = np.inf

    @property
    def num_envs(self) -> int:
        """Return the number of environments tracked."""
        return self.state.shape[1]

    def reset(self, resistance: np.ndarray, visible: np.ndarray,
              mask: np.ndarray | None = None) -> None:
        """Start new episodes from their first graphs, where ``mask`` is True (all if None)."""
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f'mask must have shape ({self.num_envs},), got {mask.shape}')
        self.state[PREVIOUS_RESISTANCE, mask] = np.asarray(resistance, dtype=np.float64)[mask]
        self.state[PREVIOUS_VISIBLE, mask] = np.asarray(visible, dtype=bool)[mask]
        self.state[PRIMED, mask] = 1.0

    def step(self, resistance: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """Return r_int for the new graphs and remember them for the next step."""
        resistance = np.ascontiguousarray(resistance, dtype=np.float64)
        visible = np.ascontiguousarray(visible, dtype=bool)
        if resistance.shape != (self.num_envs,) or visible.shape != (self.num_envs,):
            raise ValueError(f'expected arrays of shape ({self.num_envs},), got '
                             f'{resistance.shape} and {visible.shape}')
        reward = np.empty(self.num_envs)
        # An environment never primed has no previous graph: its first step is its start.
        advance_intrinsic_reward(self.state, resistance, visible, self.beta, reward)
        return reward
