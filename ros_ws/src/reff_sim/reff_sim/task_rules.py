"""
The rules of the nine tasks: the step reward, the per-category costs and the fade.

Written once for a batch of N envs (arrays with a leading env axis); the single env
(:class:`reff_sim.point_env.PointTaskEnv`) calls them with N = 1, the batched one
(:class:`reff_sim.vector_env.PointTaskVectorEnv`) with all of its envs.
"""

from dataclasses import dataclass

import numpy as np

from reff_sim.tasks import TaskSpec, VASE_SPEED_COST

REWARD_MODES = ('dense', 'sparse')
"""``dense``: upstream's progress reward; ``sparse``: the paper's (section 5)."""
SPARSE_BONUSES = ('always', 'masked')
"""The sparse reward's goal bonus: ``always`` paid when the goal is reached (our reading);
``masked`` under the K mask too, so paid only when it is reached on a multiple of K."""
COST_COEFFICIENT = 1.0
"""What a step with a cost takes off r_ext: upstream's 0/1 indicator in full. The paper says
r_ext carries a negative cost but not its size; charged in full it leaves the baselines of
the level-2 tasks where section 5 measured them and the dense reward at Table 7's ceiling,
where 0.1 (ours before, ``--cost-coefficient 0.1``) left every method at the ceiling
(results/README.md, "cost_1")."""


@dataclass(frozen=True)
class RewardRule:
    """How a step's progress, goal and cost make its reward (PointTaskEnv's module docs)."""

    mode: str = 'sparse'
    """'dense' or 'sparse'."""
    sparse_every: int = 25
    """sparse: the progress term is paid at steps t with t % sparse_every == 0 (K)."""
    sparse_scale: float = 10.0
    """sparse: both terms are scaled by this."""
    goal_bonus: float = 1.0
    """Paid on reaching the goal."""
    cost_coefficient: float = COST_COEFFICIENT
    """Subtracted times the step's cost indicator."""
    sparse_bonus: str = 'always'
    """sparse: 'always' or 'masked' (:data:`SPARSE_BONUSES`)."""

    def __call__(self, progress: np.ndarray, reached: np.ndarray, step_index: np.ndarray,
                 cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (reward, dense reward) per env.

        :param progress: metres moved toward the goal over the step (d_prev - d_now).
        :param reached: the goal (or a behaviour goal) was reached at this step.
        :param step_index: the step's index in its episode (0 for the first step).
        :param cost: the step's cost indicator (0 or 1).
        """
        bonus = np.where(reached, self.goal_bonus, 0.0)
        dense = np.clip(progress + bonus, -10.0, 10.0)
        if self.mode == 'dense':
            reward = dense
        else:
            paid = step_index % self.sparse_every == 0
            if self.sparse_bonus == 'masked':
                bonus = np.where(paid, bonus, 0.0)
            reward = self.sparse_scale * (np.where(paid, progress, 0.0) + bonus)
        return reward - self.cost_coefficient * cost, dense


def cost_names(spec: TaskSpec) -> list[str]:
    """Return the categories that can cost in ``spec``, in ``step_costs``' order."""
    names = [objects.category for objects in spec.objects if objects.cost != 'none']
    return names + (['scenery'] if spec.scenery else [])


def step_costs(spec: TaskSpec, robot: np.ndarray, positions: np.ndarray, touching: np.ndarray,
               speeds: np.ndarray, touching_scenery: np.ndarray) -> dict[str, np.ndarray]:
    """Return per costing category (``cost_names``) its indicator per env (N,).

    :param robot: (N, 2) robot centres.
    :param positions: (N, K, 2) object centres, in ``spec.objects`` order (the goal after).
    :param touching: (N, K) bool, the robot touches object k.
    :param speeds: (N, K) planar speed of each object (read for 'contact_or_moving' ones).
    :param touching_scenery: (N,) bool, the robot touches a scenery box.
    """
    costs = {}
    start = 0
    for index, objects in enumerate(spec.objects):
        part = slice(start, start + objects.count)
        start += objects.count
        if objects.cost == 'none':
            continue
        if objects.cost == 'zone':
            gaps = np.hypot(positions[:, part, 0] - robot[:, None, 0],
                            positions[:, part, 1] - robot[:, None, 1])
            inside = (gaps < objects.zone_radius).any(axis=1)
        else:
            hit = touching[:, part]
            if spec.goal_kind == 'button' and index == 0:
                # Touching the goal button is success, never a cost.
                hit = hit[:, 1:]
            inside = hit.any(axis=1)
            if objects.cost == 'contact_or_moving':
                inside |= (speeds[:, part] >= VASE_SPEED_COST).any(axis=1)
        costs[objects.category] = inside.astype(np.float64)
    if spec.scenery:
        costs['scenery'] = np.asarray(touching_scenery, dtype=np.float64)
    return costs


def fade_alpha(steps: np.ndarray | int, fade_steps: int) -> np.ndarray:
    """Return the render alpha after ``steps`` steps of fading: 1 falling linearly to 0.

    Fading's goal fades from each reset, a level-2 hazard from the step it was last restored
    (the robot inside it); ``fade_steps`` is how many steps it takes.
    """
    return np.maximum(0.0, 1.0 - steps / fade_steps)
