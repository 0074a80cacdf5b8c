"""
reff_sim: a PyBullet simulator of the paper's Point-robot tasks, and their Gymnasium envs.

Importing the package registers nine ids, ``reff/Navigation0-v0`` to
``reff/Fading2-v0`` (tasks navigation, building, fading; levels 0, 1, 2), each
limited to 1000 steps. The fading ids take ``fade_mode`` ('render', their default: the goal
fades in the picture only, as upstream's; 'lidar': from its LiDAR too), e.g.
``gymnasium.make('reff/Fading1-v0', fade_mode='lidar')``.

Every id takes ``robot_model``: 'upstream' (the default, Safety-Gymnasium's Point dynamics)
or 'first_order' (our earlier velocity model), e.g. ``gymnasium.make('reff/Navigation1-v0',
robot_model='first_order')``.

``gymnasium.make_vec(id, num_envs=N)`` gives the batched env of that id
(:class:`reff_sim.vector_env.PointTaskVectorEnv`: N envs in one PyBullet world, stepped
together); ``vectorization_mode='sync'`` gives a ``SyncVectorEnv`` of N single envs.

Numba's cache for the simulator's kernels (:mod:`reff_sim.lidar`) is keyed, like
reff_reward's, to the sources of both packages (:mod:`reff_reward.kernel_cache`); it is
configured here before any of them is imported.
"""

import gymnasium

from reff_reward import kernel_cache
from reff_sim.tasks import LEVELS, TASKS

KERNEL_CACHE_DIR = kernel_cache.configure()
"""Where Numba caches the compiled kernels of this tree (set when reff_reward was imported)."""

ENV_IDS = []
for _task in TASKS:
    for _level in LEVELS:
        _env_id = f'reff/{_task.capitalize()}{_level}-v0'
        _kwargs = {'task': _task, 'level': _level, 'robot_model': 'upstream'}
        if _task == 'fading':
            # Upstream's (and the paper's) fade: the picture only; 'lidar' hides the goal too.
            _kwargs['fade_mode'] = 'render'
        if _env_id not in gymnasium.registry:
            gymnasium.register(_env_id, entry_point='reff_sim.point_env:PointTaskEnv',
                               vector_entry_point='reff_sim.vector_env:PointTaskVectorEnv',
                               max_episode_steps=1000, kwargs=_kwargs)
        ENV_IDS.append(_env_id)
