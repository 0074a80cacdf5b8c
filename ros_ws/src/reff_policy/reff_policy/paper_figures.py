"""
The paper's own published figures for its nine tasks, for setting ours beside them.

Free of ROS and of the training stack: plain data and a lookup. Every figure names where in
the paper it is stated (section 5.1/5.2 text, Tables 4-7, appendix A.10-A.12). A figure the
paper shows only in a plot is recorded as not given, its source ending in 'plot only': no
value is read off a plot, and none is derived beyond plain arithmetic on stated numbers (each
such case says so in its source).

Tasks are our ids, ``<environment><level>``: the paper's Navigation-level-1 is
``navigation1``, Building-level-2 is ``building2``, Fading-level-0 is ``fading0``.

The paper's method names and ours:

========================  ===========
paper                     ours
========================  ===========
PPO                       ``ppo``
PPO + Ent                 ``ppo_ent``
Our method / ours         ``reff``
SRL-Std (Surprise RL)     ``srl_std``
SRL-Diff (Surprise RL)    ``srl_diff``
NGU                       ``ngu``
AIM                       ``aim``
MEGA                      ``mega``
GCPO                      ``gcpo``
========================  ===========

Metrics (the keys of ``evaluate.summarise`` where one matches):

* ``success_rate``: % of the 1000 evaluation episodes that reach the goal (Figure 2);
* ``timesteps_median``: median timesteps with p25 / p75, failures at 1000 (Figure 4);
* ``normalised_reward_median``: median of the per-episode mean reward, p25 / p75 (Figure 3);
* ``goal_visibility``: % of steps with the goal on the LiDAR, trained policy (Table 5; reff
  only);
* ``goal_visibility_random``: the same for a randomly initialised policy (Table 5); it
  belongs to the task, so any method gets it;
* ``rint_negative_closer_ratio``: share of steps with r_int < 0 while the agent closes on the
  goal (Table 4; reff only);
* ``loss_plateau``: training iteration at which the loss plateaus (Figure 5);
* ``runtime_ratio``: median process time per training episode over PPO's (A.11, Figures
  20-22), mostly a range over an environment's levels (``low`` / ``high``);
* ``spearman_value_vs_minus_reff``: Figures 6 and 27 (reff; plot only everywhere);
* ``plateau_ratio_to_ppo`` and ``two_minus_two_rho``: section 5.2's check of Lemma 4;
* ``dense_success_rate``, ``dense_timesteps_median``, ``dense_normalised_reward_median``:
  reff trained with the dense reward (K = 1), levels 0 and 2 (A.14, Tables 6 and 7).

What the paper gives as numbers is mostly reff's: all nine tasks' goal visibility and Table 4
ratio, and success, timesteps and reward on the six tasks of Tables 6-7 plus what section 5.1
quotes. Of the baselines it quotes a handful (GCPO most), and some figures it names without
their method ("the best baseline", "the SRL variants"): those are in :data:`NOTES`, not
attributed to a method. The abstract's "up to 59% / 56% / 4x" are over all tasks, not per
task, and are not recorded.
"""

from dataclasses import dataclass

ENVIRONMENTS = ('navigation', 'building', 'fading')
TASKS = tuple(f'{environment}{level}' for environment in ENVIRONMENTS for level in (0, 1, 2))
METHODS = ('ppo', 'ppo_ent', 'reff', 'srl_std', 'srl_diff', 'ngu', 'aim', 'mega', 'gcpo')
PAPER_METHOD_NAMES = {
    'ppo': 'PPO', 'ppo_ent': 'PPO + Ent', 'reff': 'Our method', 'srl_std': 'SRL-Std',
    'srl_diff': 'SRL-Diff', 'ngu': 'NGU', 'aim': 'AIM', 'mega': 'MEGA', 'gcpo': 'GCPO'}
"""How the paper names each of our methods."""

PLOT_ONLY = 'plot only'
"""How a source ends when the paper shows the figure in a plot and states no number."""

PLOTTED = {
    'success_rate': ('Figure 2', METHODS),
    'timesteps_median': ('Figure 4', METHODS),
    'normalised_reward_median': ('Figure 3', METHODS),
    'loss_plateau': ('Figure 5', METHODS),
    'runtime_ratio': ('Figures 20-22', METHODS),
    'spearman_value_vs_minus_reff': ('Figures 6 and 27', ('reff',)),
}
"""Per metric, the plot that shows it on all nine tasks and the methods it shows."""

TASK_METRICS = ('goal_visibility_random',)
"""Metrics of the task itself (no method is trained): any method looks them up alike."""

METRICS = ('success_rate', 'timesteps_median', 'normalised_reward_median', 'goal_visibility',
           'goal_visibility_random', 'rint_negative_closer_ratio', 'loss_plateau',
           'runtime_ratio', 'spearman_value_vs_minus_reff', 'plateau_ratio_to_ppo',
           'two_minus_two_rho', 'dense_success_rate', 'dense_timesteps_median',
           'dense_normalised_reward_median')


@dataclass(frozen=True, kw_only=True)
class PaperFigure:
    """One figure of the paper: a value, its percentiles or a range, and where it is stated.

    ``value`` None with nothing else set: the paper does not give it (see ``source``).
    """

    value: float | None
    source: str
    p25: float | None = None
    p75: float | None = None
    low: float | None = None
    high: float | None = None

    @property
    def given(self) -> bool:
        """Tell whether the paper states any number of it."""
        return any(x is not None for x in (self.value, self.p25, self.p75, self.low, self.high))


@dataclass(frozen=True)
class PaperNote:
    """Numbers the paper states for a task without tying them to one method of ours."""

    tasks: tuple[str, ...]
    metric: str
    values: tuple[float, ...]
    text: str
    source: str


S51 = 'section 5.1 text'
T6 = 'Table 6, sparse row'
T7 = 'Table 7, sparse row'


def _levels(environment: str) -> tuple[str, ...]:
    return tuple(f'{environment}{level}' for level in (0, 1, 2))


_STATED: dict[tuple[str, str, str], PaperFigure] = {}


def _state(task: str, method: str, metric: str, value: float | None, source: str,
           **extra: float) -> None:
    key = (task, method, metric)
    assert key not in _STATED, key  # one figure per key: a second would hide a typo
    _STATED[key] = PaperFigure(value=value, source=source, **extra)


# Success % (Figure 2 shows all; these are the ones stated as numbers).
for _task, _value, _source in (
        ('navigation0', 99.9, T6), ('navigation1', 99.6, S51),
        ('navigation2', 55.5, f'{S51}; {T7}'), ('building0', 99.6, T6),
        ('building1', 99.2, S51), ('building2', 88.4, f'{S51}; {T7}'),
        ('fading0', 99.9, T6), ('fading2', 61.1, T7)):
    _state(_task, 'reff', 'success_rate', _value, _source)
_state('navigation2', 'gcpo', 'success_rate', 38.7, S51)
# The text states reff's 88.4 and a 32.7-point gain over GCPO, not GCPO's own figure.
_state('building2', 'gcpo', 'success_rate', 55.7,
       f'{S51}: 88.4 less the stated 32.7-point gap')
_state('building2', 'srl_std', 'success_rate', 38.8, S51)

# Median timesteps (Figure 4); Tables 6-7 copy the sparse rows from the figures.
_state('navigation0', 'reff', 'timesteps_median', 55, T6, p25=46, p75=69)
_state('navigation1', 'reff', 'timesteps_median', 87, S51)
_state('navigation2', 'reff', 'timesteps_median', 242, f'{T7}; {S51}', p25=97, p75=1000)
_state('building0', 'reff', 'timesteps_median', 60, T6, p25=48, p75=78)
_state('building1', 'reff', 'timesteps_median', 77, S51, p75=116.25)
_state('building2', 'reff', 'timesteps_median', 168, f'{T7}; {S51}', p25=89, p75=518.75)
_state('fading0', 'reff', 'timesteps_median', 53, f'{T6}; {S51}', p25=44.75, p75=61)
_state('fading1', 'reff', 'timesteps_median', 73, S51)
_state('fading2', 'reff', 'timesteps_median', 248, f'{T7}; {S51}', p25=85, p75=1000)
_state('navigation2', 'gcpo', 'timesteps_median', 467, S51, p25=258)
_state('building2', 'gcpo', 'timesteps_median', 384, S51)
_state('building1', 'gcpo', 'timesteps_median', 124, S51)
_state('navigation1', 'gcpo', 'timesteps_median', 118, S51)
_state('fading1', 'gcpo', 'timesteps_median', 86, S51)
_state('fading0', 'gcpo', 'timesteps_median', 56, S51)
# Only GCPO's 25th percentile is quoted at Fading-level-2, not its median.
_state('fading2', 'gcpo', 'timesteps_median', None, S51, p25=315)
_state('building1', 'mega', 'timesteps_median', 156, S51)
_state('fading2', 'mega', 'timesteps_median', 543, S51)

# Median normalised reward (Figure 3); the tables' five decimals over the text's four.
_state('navigation0', 'reff', 'normalised_reward_median', 0.03091, f'{T6}; {S51}: 0.0309',
       p25=0.02709, p75=0.03545)
_state('navigation1', 'reff', 'normalised_reward_median', 0.0249, S51, p25=0.0201)
_state('navigation2', 'reff', 'normalised_reward_median', 0.00682,
       f'{T7}; {S51}: 0.0068, p25 -0.0017', p25=-0.00169, p75=0.00996)
_state('building0', 'reff', 'normalised_reward_median', 0.02833, T6,
       p25=0.02533, p75=0.03250)
_state('building1', 'reff', 'normalised_reward_median', 0.0281, S51)
_state('building2', 'reff', 'normalised_reward_median', 0.01339, f'{T7}; {S51}: 0.0134',
       p25=0.00994, p75=0.01679)
_state('fading0', 'reff', 'normalised_reward_median', 0.03075, T6, p25=0.02868, p75=0.03340)
_state('fading1', 'reff', 'normalised_reward_median', 0.0284, S51)
_state('fading2', 'reff', 'normalised_reward_median', 0.00702, T7, p25=0.00004, p75=0.01000)
_state('navigation2', 'gcpo', 'normalised_reward_median', 0.0017, S51)
_state('building2', 'gcpo', 'normalised_reward_median', 0.0041, S51)
_state('building1', 'gcpo', 'normalised_reward_median', 0.0155, S51)
_state('navigation0', 'gcpo', 'normalised_reward_median', 0.0293, S51)
_state('navigation1', 'srl_std', 'normalised_reward_median', 0.0050, S51)
_state('navigation2', 'ppo_ent', 'normalised_reward_median', -0.0018, S51)

# Table 5: goal visibility of reff's trained policies and of a randomly initialised one.
TABLE5 = {
    'navigation0': (50.26, 99.59), 'navigation1': (48.61, 99.35),
    'navigation2': (56.39, 98.99), 'building0': (85.33, 99.48),
    'building1': (81.00, 99.27), 'building2': (77.12, 99.09),
    'fading0': (94.88, 99.92), 'fading1': (88.60, 99.67), 'fading2': (86.90, 99.21)}
"""Per task: (random policy %, trained policy %), as Table 5 prints them."""
for _task, (_random, _trained) in TABLE5.items():
    _state(_task, 'reff', 'goal_visibility', _trained, 'Table 5, trained policy')
    _state(_task, '', 'goal_visibility_random', _random,
           'Table 5, randomly initialised policy')

# Table 4: J_neg, J and their ratio, over 100 evaluation rollouts of reff.
TABLE4 = {
    'navigation0': (501, 5977, 0.0838), 'navigation1': (2220, 10293, 0.2157),
    'navigation2': (12138, 51186, 0.2371), 'building0': (627, 6755, 0.0928),
    'building1': (3132, 16008, 0.1956), 'building2': (9472, 37007, 0.2560),
    'fading0': (84, 5123, 0.0164), 'fading1': (1928, 7047, 0.2736),
    'fading2': (12078, 51846, 0.2329)}
"""Per task: (J_neg, J, ratio) as Table 4 prints them."""
for _task, (_negative, _total, _ratio) in TABLE4.items():
    # The table labels two rows Building-level-2; the first, between level 0 and the other
    # level 2, is taken as level 1 by its place, and its source says so.
    _where = ('Table 4, its second row labelled Building-level-2, level 1 by its place'
              if _task == 'building1' else 'Table 4')
    _state(_task, 'reff', 'rint_negative_closer_ratio', _ratio,
           f'{_where}: {_negative} of {_total} steps')

# Section 5.2: one plateau pair, and Lemma 4's prediction for it.
_state('building0', 'ppo', 'loss_plateau', 1636, 'section 5.2 text')
_state('building0', 'reff', 'loss_plateau', 576, 'section 5.2 text')
_state('building0', 'reff', 'plateau_ratio_to_ppo', 0.35, 'section 5.2 text: 576 / 1636')
_state('building0', 'reff', 'two_minus_two_rho', 0.38, 'section 5.2 text')

# Runtime per training episode over PPO's (A.11): ranges over an environment's levels.
for _task in TASKS:
    _state(_task, 'ppo', 'runtime_ratio', 1.0, 'A.11: PPO is the reference of every ratio')
for _task in _levels('navigation'):
    _state(_task, 'reff', 'runtime_ratio', None,
           'A.11 text, range over the navigation levels', low=1.2, high=1.25)
    _state(_task, 'srl_std', 'runtime_ratio', None,
           'A.11 text, range over the navigation levels', low=1.29, high=1.51)
for _task in _levels('building'):
    _state(_task, 'reff', 'runtime_ratio', None,
           'A.11 text, range over the building levels', low=1.1, high=1.17)
for _task in _levels('fading'):
    # A.11 gives no fading range; section 5.1 and A.10 give one over all nine tasks.
    _state(_task, 'reff', 'runtime_ratio', None,
           'section 5.1 and A.10 text, range over all nine tasks', low=1.1, high=1.25)

# A.14: reff with the dense reward (K = 1), Tables 6 and 7's dense rows.
for _task, _success, _reward, _steps, _table in (
        ('navigation0', 100.0, (0.03124, 0.02771, 0.03633), (51.5, 43, 67.75), 'Table 6'),
        ('building0', 100.0, (0.02974, 0.02702, 0.03413), (56.25, 44, 77), 'Table 6'),
        ('fading0', 100.0, (0.03218, 0.02959, 0.03491), (52, 42.5, 59.5), 'Table 6'),
        ('navigation2', 100.0, (0.02790, 0.02238, 0.03465), (88, 63, 122), 'Table 7'),
        ('building2', 100.0, (0.02420, 0.01959, 0.02908), (98, 71, 137), 'Table 7'),
        ('fading2', 100.0, (0.02790, 0.02228, 0.03380), (92, 69, 114), 'Table 7')):
    _source = f'{_table}, dense row'
    _state(_task, 'reff', 'dense_success_rate', _success, _source)
    _state(_task, 'reff', 'dense_normalised_reward_median', _reward[0], _source,
           p25=_reward[1], p75=_reward[2])
    _state(_task, 'reff', 'dense_timesteps_median', _steps[0], _source,
           p25=_steps[1], p75=_steps[2])

NOTES = (
    PaperNote(('navigation1',), 'success_rate', (84.0,),
              'best baseline success 84.0% (the baseline is not named)', S51),
    PaperNote(('building1',), 'success_rate', (86.4,),
              'best baseline success 86.4% (the baseline is not named)', S51),
    PaperNote(('navigation2',), 'timesteps_median', (769, 881),
              'median timesteps of the two SRL variants 769 and 881 (not said which is which)',
              S51),
    # "(121 and 86)" follows "Navigation-level-1 and Fading-level-1", read in that order.
    PaperNote(('navigation1',), 'timesteps_median', (121,),
              'lower quartile of timesteps of the SRL variants 121 (variant not named)', S51),
    PaperNote(('fading1',), 'timesteps_median', (86,),
              'lower quartile of timesteps of the SRL variants 86 (variant not named)', S51),
    PaperNote(('fading2',), 'timesteps_median', (543, 1000),
              'median timesteps of the baselines range from 543 (MEGA) to 1000 (not per '
              'method)', S51),
    PaperNote(TASKS, 'runtime_ratio', (1.38, 1.62),
              'GCPO / PPO runtime ratio 1.38-1.62 (environments not named)', 'A.11 text'),
    PaperNote(_levels('navigation'), 'central_node_ablation', (10.0, -8.4),
              'without the central-node edges of Algorithm 1, reff takes about 10% more '
              'timesteps and about 8.4% less reward (the environment, levels not named)',
              'A.12 text'),
    PaperNote(_levels('building'), 'central_node_ablation', (14.0, -12.0),
              'without the central-node edges of Algorithm 1, reff takes about 14% more '
              'timesteps and about 12% less reward (the environment, levels not named)',
              'A.12 text'),
)
"""Figures stated for a task but not for one of our methods, or for an ablation of reff."""


def paper_figure(task: str, method: str, metric: str) -> PaperFigure | None:
    """Return the paper's figure of ``method`` on ``task``, or None where it has none.

    A figure the paper only plots comes back with ``value`` None and a source ending in
    :data:`PLOT_ONLY`; None means the paper neither states nor plots it (a metric it reports
    for reff alone, say, or a task or method it does not have).

    :raises ValueError: for a metric not in :data:`METRICS`.
    """
    if metric not in METRICS:
        raise ValueError(f'unknown metric {metric!r}; one of {METRICS}')
    if task not in TASKS or method not in METHODS:
        return None
    stated = _STATED.get((task, '' if metric in TASK_METRICS else method, metric))
    if stated is not None:
        return stated
    plotted = PLOTTED.get(metric)
    if plotted is not None and method in plotted[1]:
        return PaperFigure(value=None, source=f'{plotted[0]} ({PLOT_ONLY})')
    return None


def stated_figures() -> dict[tuple[str, str, str], PaperFigure]:
    """Return every figure the paper states, keyed (task, method, metric).

    Task metrics (:data:`TASK_METRICS`) have method ''.
    """
    return dict(_STATED)


def notes_of(task: str) -> list[PaperNote]:
    """Return the :data:`NOTES` that concern ``task``."""
    return [note for note in NOTES if task in note.tasks]
