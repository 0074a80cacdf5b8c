"""
RewardSettings: the reward's tunables and their defaults, written once.

The training config (``TrainConfig.reward``: ``reff_train --tau/--alpha/--beta/--max-dist``),
the reward node's config (its parameters of those names) and bag evaluation
(``evaluate_bag(reward=...)``) each hold one; the simulator's LiDAR range and the
scan-set reward take their defaults from it. The defaults are
the paper's (Table 3: tau 0.1, alpha 10, beta 5) and Safety-Gymnasium's 3 m LiDAR.
"""

from dataclasses import dataclass

from reff_reward.graph import DEFAULT_MAX_DIST, GraphConfig
from reff_reward.intrinsic_reward import DEFAULT_ALPHA, DEFAULT_BETA, RewardWeights
from reff_reward.segmentation import DEFAULT_TAU


@dataclass(frozen=True)
class RewardSettings:
    """What a user may tune of the effective-resistance reward."""

    tau: float = DEFAULT_TAU
    """Algorithm 2's join threshold on consecutive vicinities."""
    alpha: float = DEFAULT_ALPHA
    """Weight of r_int in r_total = r_ext + alpha * r_int."""
    beta: float = DEFAULT_BETA
    """Magnitude of r_int when the goal is lost (-beta) or recovered (+beta)."""
    max_dist: float = DEFAULT_MAX_DIST
    """Distance in metres at which a vicinity reaches 0 (the LiDAR's range); 0 where scans
    carry their own (the reward node and bag evaluation then use each scan's range_max)."""

    def weights(self) -> RewardWeights:
        """Return alpha and beta as the core's RewardWeights (ValueError when out of range)."""
        return RewardWeights(alpha=self.alpha, beta=self.beta)

    def graph(self, wrap: bool = True) -> GraphConfig:
        """Return tau and max_dist as the core's graph configuration."""
        return GraphConfig(tau=self.tau, max_dist=self.max_dist, wrap=wrap)


DEFAULTS = RewardSettings()
