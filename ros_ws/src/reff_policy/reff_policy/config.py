"""
Typed training configuration, with the paper's settings as defaults.

How we read Table 2. "Batch Size 2048" and "Num Episodes between Policy Update = 2"
(two episodes of at most 1000 steps, about 2000 transitions) agree on about 2048
transitions per update: ``rollout_steps = 103`` steps in each of the 20 environments
(2060 transitions), in minibatches of 512, 4 epochs, about 970 updates in 2M steps. The
paper's evidence asks for that many updates: Figure 5 puts value-loss plateaus at
iterations 576 to 1636, and A.13 tracks a clear fall of the action std. Our earlier
reading (``--rollout-steps 2000 --minibatch-size 2048``: 2 episodes per environment,
40,000 transitions, 50 updates in 2M steps) stays an option; results/README.md compares
the two.
"""

import argparse
import ast
from dataclasses import asdict, dataclass, field, fields, is_dataclass
import functools
import inspect
import textwrap
import typing

from reff_policy.baselines.baseline_config import (
    AIMConfig, GCPOConfig, MEGAConfig, NGUConfig, SurpriseConfig)
from reff_reward.reward_settings import RewardSettings
from reff_sim.task_rules import COST_COEFFICIENT

BASELINES = ('srl_std', 'srl_diff', 'ngu', 'aim', 'mega', 'gcpo')
"""The paper's other baselines (section 5), in :mod:`reff_policy.baselines`."""
METHODS = ('ppo', 'ppo_ent', 'reff') + BASELINES


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; one seed makes it repeat."""

    task: str = 'navigation'
    """navigation, building or fading."""
    level: int = 1
    """Difficulty level 0-2."""
    method: str = 'reff'
    """ppo, ppo_ent (entropy bonus), reff (PPO on r_ext + alpha * r_int), or a baseline:
    srl_std, srl_diff, ngu, aim, mega, gcpo."""
    seed: int = 1
    """Seeds Python, NumPy, torch and every environment."""
    total_steps: int = 2_000_000
    """Environment steps over all environments."""
    num_envs: int = 20
    """Parallel environments (Table 2)."""
    rollout_steps: int = 103
    """Steps per environment between updates (x 20 environments: about Table 2's 2048;
    see the module doc; 2000 is our earlier reading)."""
    minibatch_size: int = 512
    """Transitions per gradient step (4 per epoch; 2048 with the earlier reading)."""
    epochs: int = 4
    """Passes over each rollout."""
    learning_rate: float = 1e-4
    """Adam's step size (Table 2)."""
    gamma: float = 0.99
    """Discount factor (Table 2)."""
    gae_lambda: float = 0.95
    """GAE's lambda."""
    clip: float = 0.2
    """PPO's clip range epsilon (Table 2)."""
    entropy_coefficient: float | None = None
    """None: 0.01 for ppo_ent, 0 otherwise."""
    value_coefficient: float = 0.5
    """Weight of the value loss in PPO's loss."""
    max_grad_norm: float = 0.5
    """Gradients are clipped to this global norm."""
    bound_coefficient: float = 0.0
    """Weight of a penalty on the Gaussian mean's squared excess beyond the action bound +-1
    (0: none, the paper's). A failing seed's mean often leaves the bound, where the clipped
    action no longer moves with it (results/README.md, "bound_penalty_cost1_2M")."""
    hidden: int = 256
    """Width of the shared two-layer MLP."""
    reward: RewardSettings = field(default_factory=RewardSettings, metadata={'flat': True})
    """reff's reward (tau, alpha, beta, max_dist), as the reward node and bag evaluation
    take it; its options have no prefix: --tau, --alpha, --beta, --max-dist."""
    robot_model: str = 'upstream'
    """Robot dynamics: 'upstream' (Safety-Gymnasium's Point, the paper's: the force saturates
    at |throttle| >= 0.05, no sideways grip, a chattering yaw servo) or 'first_order' (our
    earlier velocity model, on which the results before it were trained)."""
    reward_mode: str = 'sparse'
    """Extrinsic reward: 'sparse' (K = 25, x10; the paper's) or 'dense' (upstream's)."""
    sparse_every: int = 25
    """The sparse reward's K: its progress term is paid every K steps (the paper's 25; 1 pays
    it every step, the paper's dense reward of A.14, still x10)."""
    sparse_bonus: str = 'always'
    """The sparse reward's goal bonus: 'always' paid on reaching the goal (our reading of
    section 3.1) or 'masked' by the K mask too (paid only on reaching it at a multiple of K)."""
    cost_coefficient: float = COST_COEFFICIENT
    """Subtracted from r_ext on each step with a cost (upstream's 0/1 indicator: a hazard,
    a touched gremlin, robot, vase, wrong button or scenery). The paper says r_ext carries a
    negative cost but not its size; in full (1) it gives section 5's baselines and Table 7's
    dense row (results/README.md, "cost_1"); 0.1 was ours before."""
    fade_mode: str = 'render'
    """Fading tasks: 'render' (the goal fades in the picture only, as upstream's and the
    paper's; it stays on the LiDAR) or 'lidar' (the goal's LiDAR fades to 0 over 150 steps
    too; the earlier fading1 results)."""
    layout_mode: str = 'upstream'
    """Layouts: 'upstream' (each object within the extent shrunk by its keepout, the goal
    zone drawn last, as Safety-Gymnasium; the paper's) or 'unshrunk' (the whole extent, our
    earlier sampling, on which the results before it were trained)."""
    graph_lidar: str = 'observed'
    """What reff's graph is built from: 'observed' (the policy's LiDAR, upstream's aliased
    pseudo-LiDAR; the paper's) or 'unaliased' (the same readings without aliasing, each
    object in one bin; ours). The policy observes the aliased LiDAR either way."""
    join_representatives: bool = True
    """reff's graph joins the categories' representatives to each other (Algorithm 1's
    step 4, the paper's); --no-join-representatives leaves it out (Figure 23's ablation)."""
    vector_env: str = 'batched'
    """How the envs are stepped: 'batched' (all in one PyBullet world, as one batch;
    PointTaskVectorEnv) or 'sync' (a SyncVectorEnv of single envs, as before). The same
    seeds give the same episodes either way until a contact, which each solves in its own
    world. The baselines that set behaviour goals (MEGA, GCPO) and --gym-env use 'sync'."""
    max_episode_steps: int = 1000
    """Episode length limit (a truncation; Safety-Gymnasium's 1000)."""
    threads: int = 1
    """torch threads (1 is fastest on small machines; more oversubscribes)."""
    output: str = 'runs'
    """Folder for the run's CSV metrics and checkpoints."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many updates (and at the end)."""
    gym_env: str = ''
    """Any Gymnasium id with a Box action space instead of the task (the PPO peer check
    against Stable-Baselines3); actions are rescaled from [-1, 1]; not with reff."""
    tensorboard: bool = True
    """Also write the metrics as TensorBoard event files (``--no-tensorboard``: CSV only)."""
    srl: SurpriseConfig = field(default_factory=SurpriseConfig)
    """srl_std / srl_diff settings (``--srl-<name>``)."""
    ngu: NGUConfig = field(default_factory=NGUConfig)
    """ngu settings (``--ngu-<name>``)."""
    aim: AIMConfig = field(default_factory=AIMConfig)
    """aim settings (``--aim-<name>``)."""
    mega: MEGAConfig = field(default_factory=MEGAConfig)
    """mega's behaviour goals, also gcpo's curriculum (``--mega-<name>``)."""
    gcpo: GCPOConfig = field(default_factory=GCPOConfig)
    """gcpo settings (``--gcpo-<name>``)."""
    extra: dict = field(default_factory=dict)
    """Free-form notes stored with checkpoints."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f'unknown method {self.method!r}; choose one of {", ".join(METHODS)}')
        for name in ('total_steps', 'num_envs', 'rollout_steps', 'minibatch_size', 'epochs',
                     'threads', 'checkpoint_every', 'hidden'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name} must be at least 1, got {getattr(self, name)}')
        # reff reads an env's LiDAR layout: a reff/ id (a Safety-Gymnasium proxy) carries it.
        reff_ok = self.method == 'reff' and self.gym_env.startswith('reff/')
        if self.gym_env and self.method not in ('ppo', 'ppo_ent') and not reff_ok:
            raise ValueError('gym_env runs plain PPO (use method ppo or ppo_ent), or reff on a '
                             'reff/ id such as reff/SafetyPointButton1-v0')
        if self.robot_model not in ('upstream', 'first_order'):
            raise ValueError(f"robot_model must be 'upstream' or 'first_order', got "
                             f'{self.robot_model!r}')
        if self.sparse_every < 1:
            raise ValueError(f'sparse_every must be at least 1, got {self.sparse_every}')
        if self.reward_mode not in ('sparse', 'dense'):
            raise ValueError(f"reward_mode must be 'sparse' or 'dense', got {self.reward_mode!r}")
        if self.sparse_bonus not in ('always', 'masked'):
            raise ValueError(f"sparse_bonus must be 'always' or 'masked', got "
                             f'{self.sparse_bonus!r}')
        if not self.cost_coefficient >= 0.0:
            raise ValueError(f'cost_coefficient must be at least 0, got {self.cost_coefficient}')
        if not self.bound_coefficient >= 0.0:
            raise ValueError(f'bound_coefficient must be at least 0, got {self.bound_coefficient}')
        if self.fade_mode not in ('render', 'lidar'):
            raise ValueError(f"fade_mode must be 'render' or 'lidar', got {self.fade_mode!r}")
        if self.layout_mode not in ('upstream', 'unshrunk'):
            raise ValueError(f"layout_mode must be 'upstream' or 'unshrunk', got "
                             f'{self.layout_mode!r}')
        if self.vector_env not in ('batched', 'sync'):
            raise ValueError(f"vector_env must be 'batched' or 'sync', got {self.vector_env!r}")
        if self.graph_lidar not in ('observed', 'unaliased'):
            raise ValueError(f"graph_lidar must be 'observed' or 'unaliased', got "
                             f'{self.graph_lidar!r}')

    @property
    def entropy(self) -> float:
        """Return the entropy coefficient in force."""
        return entropy_in_force(self.method, self.entropy_coefficient)

    @property
    def env_id(self) -> str:
        """Return the Gymnasium id of the task (or ``gym_env``)."""
        return self.gym_env or f'reff/{self.task.capitalize()}{self.level}-v0'

    @property
    def run_name(self) -> str:
        """Return the run's name: task__method__seed."""
        task = self.gym_env.replace('/', '_') or f'{self.task}{self.level}'
        return f'{task}__{self.method}__{self.seed}'


def entropy_in_force(method: str, coefficient: float | None) -> float:
    """Return the entropy coefficient a run of ``method`` trains with, given or not."""
    if coefficient is not None:
        return coefficient
    return 0.01 if method == 'ppo_ent' else 0.0


KEEPING_FIELDS = ('total_steps', 'output', 'threads', 'checkpoint_every', 'tensorboard',
                  'vector_env', 'extra')
"""Fields that say how a run is kept or computed, not what it learns (the budget is checked
on its own: a longer finished run serves a shorter request)."""
GROUP_METHODS = {'reward': ('reff',), 'srl': ('srl_std', 'srl_diff'), 'ngu': ('ngu',),
                 'aim': ('aim',), 'mega': ('mega', 'gcpo'), 'gcpo': ('gcpo',)}
"""The methods whose training reads each group of settings (but ``EVERY_METHOD``)."""
EVERY_METHOD = ('reward.max_dist',)
"""Grouped settings every method's training reads (the LiDAR's range sets the envs')."""
LEGACY_VALUES = {'cost_coefficient': 0.1, 'sparse_bonus': 'always', 'fade_mode': 'lidar',
                 'layout_mode': 'unshrunk', 'robot_model': 'first_order',
                 'graph_lidar': 'observed', 'join_representatives': True, 'sparse_every': 25,
                 'bound_coefficient': 0.0}
"""What runs stored before a field existed trained with (checkpoint.py's ``trained_*`` read
their checkpoints by it too)."""
LEGACY_LIDAR_RANGE = 3.0
"""The LiDAR range (m) runs trained with before it was a setting: upstream's pseudo-LiDAR's,
frozen here whatever the default becomes."""


def _flat(settings: dict, method: str) -> dict[str, object]:
    """Return the settings that shape ``method``'s training, groups as ``group.name``."""
    flat: dict[str, object] = {}
    for name, value in settings.items():
        if name in KEEPING_FIELDS:
            continue
        if name in GROUP_METHODS:
            if isinstance(value, dict):
                flat.update({f'{name}.{key}': item for key, item in value.items()
                             if method in GROUP_METHODS[name]
                             or f'{name}.{key}' in EVERY_METHOD})
            continue
        flat[name] = value
    flat['entropy_coefficient'] = entropy_in_force(method, flat.get('entropy_coefficient'))
    return flat


def run_differences(stored: dict, config: TrainConfig) -> list[str]:
    """Return ``name: stored -> requested`` where a run's stored config differs from ``config``.

    ``stored`` is the JSON a checkpoint keeps (``extra['config']``). Only settings that
    shape what is learnt count; a setting the stored run predates counts at the value it
    then had (:data:`LEGACY_VALUES`), or not at all if that is unknown.
    """
    stored = dict(stored)
    if 'reward' not in stored:
        # Runs before RewardSettings kept tau, alpha and beta at the top level.
        stored['reward'] = {key: stored.pop(key) for key in ('tau', 'alpha', 'beta')
                            if key in stored}
    # The LiDAR range was 3 m before it was a setting.
    stored['reward'] = {'max_dist': LEGACY_LIDAR_RANGE, **stored['reward']}
    stored = {**LEGACY_VALUES, **stored}
    method = stored.get('method', config.method)
    before, wanted = _flat(stored, method), _flat(asdict(config), config.method)
    return [f'{name}: {before[name]!r} -> {value!r}' for name, value in wanted.items()
            if name in before and before[name] != value]


@functools.cache
def field_docs(config_type: type) -> dict[str, str]:
    """Return each field's docstring (the string literal right after it), joined to one line.

    These are the ``--help`` texts: the dataclass is the one place a setting is explained.
    """
    tree = ast.parse(textwrap.dedent(inspect.getsource(config_type)))
    body = tree.body[0].body
    docs = {}
    for statement, following in zip(body, body[1:]):
        if (isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name)
                and isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)):
            docs[statement.target.id] = ' '.join(following.value.value.split())
    return docs


def parser_for(config_type: type, description: str) -> argparse.ArgumentParser:
    """Return an argparse parser with one --option per dataclass field.

    A field that is itself a dataclass gives one ``--<field>-<name>`` option per
    field of it (``--ngu-k``), or ``--<name>`` where its metadata says ``flat``;
    :func:`config_from_arguments` puts them back.
    """
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    _add_options(parser, config_type, '', '')
    return parser


def _add_options(parser: argparse.ArgumentParser, config_type: type, prefix: str,
                 option_prefix: str) -> None:
    hints = typing.get_type_hints(config_type)
    defaults = config_type()
    docs = field_docs(config_type)
    for item in fields(config_type):
        if item.name == 'extra':
            continue
        kind = hints[item.name]
        default = getattr(defaults, item.name)
        option = f'--{(option_prefix + item.name).replace("_", "-").replace(".", "-")}'
        dest = prefix + item.name
        # '%' would start a format in argparse's help; the default is appended by the formatter.
        help_text = docs.get(item.name, '').replace('%', '%%') or ' '
        if is_dataclass(kind):
            flat = item.metadata.get('flat', False)
            _add_options(parser, kind, f'{dest}.', '' if flat else f'{dest}.')
        elif kind is bool:
            parser.add_argument(option, dest=dest, action=argparse.BooleanOptionalAction,
                                default=default, help=help_text)
        else:
            if kind == (float | None):
                kind = float
            parser.add_argument(option, type=kind, default=default, dest=dest, help=help_text)


def config_from_arguments(config_type: type, arguments: dict) -> object:
    """Build ``config_type`` from :func:`parser_for`'s parsed options (ValueError if bad)."""
    nested: dict[str, dict] = {}
    flat = {}
    for key, value in arguments.items():
        if '.' in key:
            group, name = key.split('.', 1)
            nested.setdefault(group, {})[name] = value
        else:
            flat[key] = value
    hints = typing.get_type_hints(config_type)
    for group, values in nested.items():
        flat[group] = hints[group](**values)
    return config_type(**flat)
