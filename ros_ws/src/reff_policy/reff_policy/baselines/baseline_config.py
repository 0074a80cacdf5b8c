"""
Typed settings of the six baselines, one frozen dataclass each.

Values are the source papers' where they give one for a setting that carries
over; the rest are ours, marked "ours", chosen for this simulator's scale
(1000-step episodes of 0.02 s, a 3 m arena, the sparse r_ext of up to 10).
"""

from dataclasses import dataclass


def _check_positive(config: object, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not value > 0:
            raise ValueError(f'{type(config).__name__}.{name} must be positive, got {value}')


@dataclass(frozen=True)
class SurpriseConfig:
    """SRL-Std and SRL-Diff (Achiam & Sastry 2017)."""

    eta0: float = 0.001
    """Bonus weight eta_0 (the authors' exploration_lambda); the weight is eta_0 /
    max(1, |mean bonus|) of the rollout, a negative mean shifted to 0 (the authors' code).
    The value is tuned on the common bonus-weight grid (results/README.md)."""
    bonus_clip: float = 1.0
    """The weighted bonus is clipped to +-bonus_clip per step (ours; see surprise.py)."""
    hidden: int = 32
    """Width of the Gaussian MLP dynamics model's two ReLU hidden layers (the authors'
    (32, 32))."""
    pool_size: int = 100_000
    """Transitions kept in the dynamics model's replay pool (the authors' max_pool_size)."""
    fit_batch: int = 10_000
    """Transitions drawn from the pool for each fit (the authors' batch_size)."""
    learning_rate: float = 1e-3
    """The dynamics model's Adam step (ours; the authors take a KL-constrained step)."""
    epochs: int = 2
    """Adam passes over each fit's batch (ours)."""
    minibatch_size: int = 1024
    """Transitions per Adam step of the dynamics model (ours)."""
    z: int = 10
    """srl_diff: the older model is the one fitted z iterations before (the paper's k;
    ours: the authors' default lag is 1)."""

    def __post_init__(self) -> None:
        _check_positive(self, 'eta0', 'bonus_clip', 'hidden', 'pool_size', 'fit_batch',
                        'learning_rate', 'epochs', 'minibatch_size', 'z')


@dataclass(frozen=True)
class NGUConfig:
    """NGU's intrinsic reward (Badia et al. 2020; their Table 5 values)."""

    weight: float = 0.3
    """beta, the weight of r_int in the training reward (NGU's largest)."""
    k: int = 10
    """Nearest neighbours in the episodic memory."""
    kernel_epsilon: float = 1e-3
    """epsilon of the inverse kernel K = eps / (d^2 / d_m^2 + eps)."""
    pseudo_count: float = 1e-3
    """c, added under the square root."""
    cluster_distance: float = 0.008
    """xi, subtracted from the normalised squared distance."""
    max_similarity: float = 8.0
    """s_max: above it the episodic reward is 0."""
    max_modulation: float = 5.0
    """L, the cap of the life-long (RND) multiplier."""
    embedding_size: int = 32
    """Size of the controllable-state embedding and of RND's output (ours)."""
    hidden: int = 128
    """Width of the embedding, inverse-dynamics and RND networks (ours)."""
    learning_rate: float = 5e-4
    """Adam step of the embedding and RND predictor (ours)."""
    epochs: int = 1
    """Passes of those networks over each rollout (ours)."""
    minibatch_size: int = 1024
    """Transitions per step of those networks (ours)."""

    def __post_init__(self) -> None:
        _check_positive(self, 'weight', 'k', 'kernel_epsilon', 'pseudo_count',
                        'max_similarity', 'max_modulation', 'embedding_size', 'hidden',
                        'learning_rate', 'epochs', 'minibatch_size')
        if self.max_modulation < 1:
            raise ValueError(f'NGUConfig.max_modulation must be >= 1, got {self.max_modulation}')


@dataclass(frozen=True)
class AIMConfig:
    """AIM (Durugkar et al. 2021): a Wasserstein-1 potential over (position, goal)."""

    weight: float = 1.0
    """Weight of r_int, the normalised potential (<= 0), in the training reward (ours; the
    authors add it with weight 1)."""
    hidden: int = 64
    """Width of the critic's one ReLU hidden layer (the authors')."""
    learning_rate: float = 1e-3
    """The critic's Adam step (the authors')."""
    penalty: float = 10.0
    """lambda of the transition penalty (the authors')."""
    bound: float = 0.1
    """Most f may change over one transition before the penalty applies (the authors')."""
    steps_per_1000: float = 10.0
    """Critic steps per 1000 transitions of each rollout (the authors' 10 every 1000 steps)."""
    minibatch_size: int = 256
    """Samples per critic step (the authors')."""

    def __post_init__(self) -> None:
        _check_positive(self, 'weight', 'hidden', 'learning_rate', 'penalty', 'bound',
                        'steps_per_1000', 'minibatch_size')


@dataclass(frozen=True)
class MEGAConfig:
    """MEGA's behaviour goals (Pitis et al. 2020), on PPO; GCPO's curriculum uses it too."""

    candidates: int = 100
    """Achieved goals drawn per choice; the least dense one is chosen (MEGA's 100)."""
    bandwidth: float = 0.1
    """Gaussian kernel bandwidth on standardised positions (MEGA's 0.1)."""
    buffer_size: int = 20000
    """Achieved positions kept for the density (most recent; ours)."""
    keep_every: int = 10
    """Keep every this-many-th position of a rollout in the buffer (ours)."""
    warmup: int = 1000
    """Positions needed before any behaviour goal is chosen (ours)."""
    max_goal_distance: float = 2.0
    """Candidates farther than this (m) from the robot at the reset are dropped: our stand-in
    for MEGA's Q cut-off of unreachable goals (ours)."""
    reach_radius: float = 0.3
    """A behaviour goal is reached with the robot's centre this close (the fading zone's)."""
    behaviour_steps: int = 250
    """mega: steps spent on a behaviour goal before the task goal is back (ours)."""
    probability: float = 1.0
    """mega: share of training episodes that start with a behaviour goal."""

    def __post_init__(self) -> None:
        _check_positive(self, 'candidates', 'bandwidth', 'buffer_size', 'keep_every',
                        'max_goal_distance', 'reach_radius', 'behaviour_steps')
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f'MEGAConfig.probability must be in [0, 1], got {self.probability}')
        if self.warmup < 0:
            raise ValueError(f'MEGAConfig.warmup must be >= 0, got {self.warmup}')


@dataclass(frozen=True)
class GCPOConfig:
    """GCPO (Xudong et al. 2024): behavioural cloning, then a self-curriculum of goals."""

    demo_episodes: int = 100
    """Scripted-planner demonstrations (successful episodes kept)."""
    bc_epochs: int = 30
    """Passes of behavioural cloning over the demonstrations (ours)."""
    bc_learning_rate: float = 1e-3
    """Behavioural cloning's Adam step (ours)."""
    bc_minibatch_size: int = 256
    """Demonstration steps per behavioural-cloning step (ours)."""
    curriculum_probability: float = 0.5
    """Share of training episodes whose goal is a curriculum goal (the rest: the task's)."""
    kl_coefficient: float = 0.1
    """Fine-tuning adds this times KL(cloned policy || policy) to PPO's loss (the authors'
    0.1); 0 turns it off."""
    value_warmup_fraction: float = 0.1
    """Share of the budget, after cloning, in which only the critic head (and the log-std)
    learn, the cloned trunk and actor frozen: the authors' 1e6 value-head steps before 1e7 of
    fine-tuning, here inside the budget."""

    def __post_init__(self) -> None:
        _check_positive(self, 'demo_episodes', 'bc_epochs', 'bc_learning_rate',
                        'bc_minibatch_size')
        if not self.kl_coefficient >= 0.0:
            raise ValueError(f'GCPOConfig.kl_coefficient must be >= 0, got {self.kl_coefficient}')
        if not 0.0 <= self.value_warmup_fraction < 1.0:
            raise ValueError('GCPOConfig.value_warmup_fraction must be in [0, 1), got '
                             f'{self.value_warmup_fraction}')
        if not 0.0 <= self.curriculum_probability <= 1.0:
            raise ValueError('GCPOConfig.curriculum_probability must be in [0, 1], got '
                             f'{self.curriculum_probability}')
