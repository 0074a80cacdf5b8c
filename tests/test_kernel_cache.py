"""Compiled kernels are never stale: Numba's cache is keyed to every kernel source."""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

import pytest

from reff_reward import kernel_cache

SRC = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'

# One r_int per environment through EffectiveResistanceReward.step (the compiled
# _reward_step): environment 0 loses the goal (-beta), environment 1 recovers it (+beta).
STEP = """
import numpy as np
import reff_reward
from reff_reward import kernel_cache
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
seen, unseen = np.zeros((4, 32)), np.zeros((4, 32))
seen[1, 0] = 0.5
reward = EffectiveResistanceReward(RewardConfig(('buttons', 'goal', 'hazards', 'gremlins')),
                                   num_envs=2)
reward.reset(np.stack([seen, unseen]))
step = reward.step(np.stack([unseen, seen]))
print(reff_reward.__file__)
print(kernel_cache._chosen)
print(repr(float(step.intrinsic[0])), repr(float(step.intrinsic[1])))
"""


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """Return a copy of the kernel packages' sources (no caches), importable from its root."""
    root = tmp_path / 'src'
    for package in kernel_cache.KERNEL_PACKAGES:
        shutil.copytree(SRC / package / package, root / package,
                        ignore=shutil.ignore_patterns('__pycache__'))
    return root


def child_env(tree: Path, cache_home: Path) -> dict:
    """Return the environment of a child that imports ``tree`` and caches under ``cache_home``."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('NUMBA_CACHE_DIR', kernel_cache.MARKER, 'PYTHONPATH')}
    env.update(PYTHONPATH=str(tree), XDG_CACHE_HOME=str(cache_home))
    return env


def run(tree: Path, env: dict, code: str = STEP) -> list[str]:
    result = subprocess.run([sys.executable, '-c', code], cwd=tree.parent, env=env,
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr
    return result.stdout.split('\n')


def step_values(tree: Path, env: dict) -> tuple[str, tuple[float, float]]:
    """Run STEP in a child; return the cache directory it used and its two r_int values."""
    module, directory, values = run(tree, env)[:3]
    assert Path(module).is_relative_to(tree), module  # the copy, not the repository
    return directory, tuple(float(v) for v in values.split())


def flip_beta(tree: Path) -> None:
    """Swap the signs of beta inside the compiled _intrinsic_reward (the copy's only)."""
    path = tree / 'reff_reward' / 'intrinsic_reward.py'
    text = path.read_text()
    lost, found = '            reward = -beta\n', '            reward = beta\n'
    assert text.count(lost) == 1 and text.count(found) == 1
    text = text.replace(lost, '@@').replace(found, lost).replace('@@', found)
    path.write_text(text)


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob('*') if p.is_file()}


def kernel_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob('*') if p.suffix in ('.nbi', '.nbc'))


def test_editing_a_kernel_that_reward_step_calls_changes_the_next_run(tree, tmp_path):
    cache_home = tmp_path / 'cache'
    env = child_env(tree, cache_home)
    root = cache_home / 'reff' / 'numba'

    first_dir, first = step_values(tree, env)
    assert first == (-5.0, 5.0)
    assert Path(first_dir).parent == root
    assert kernel_files(Path(first_dir))

    # intrinsic_reward.py changes, effective_resistance_reward.py (_reward_step's file) not.
    flip_beta(tree)
    second_dir, second = step_values(tree, env)
    assert second == (5.0, -5.0)
    assert Path(second_dir).parent == root and second_dir != first_dir
    assert os.path.isdir(first_dir)  # recent: not pruned

    # Unchanged sources: the same directory, and nothing compiled or written again.
    before = snapshot(root)
    third_dir, third = step_values(tree, env)
    assert (third_dir, third) == (second_dir, second)
    assert snapshot(root) == before
    # Nothing was cached beside the sources.
    assert not kernel_files(tree)


@pytest.mark.slow
def test_the_cache_beside_the_sources_was_stale(tree, tmp_path):
    """Numba's default (before kernel_cache): the edit above goes unseen."""
    (tree / 'reff_reward' / '__init__.py').write_text('"""No kernel cache configured."""\n')
    env = child_env(tree, tmp_path / 'cache')
    assert step_values(tree, env)[1] == (-5.0, 5.0)
    assert kernel_files(tree / 'reff_reward' / '__pycache__')
    flip_beta(tree)
    assert step_values(tree, env)[1] == (-5.0, 5.0)  # stale: the new code would give (5, -5)


def test_the_key_follows_every_source_of_both_packages(tree):
    dirs = [str(tree / p) for p in kernel_cache.KERNEL_PACKAGES]
    key = kernel_cache.source_key(dirs)
    assert key == kernel_cache.source_key(dirs)
    assert len(key) == kernel_cache.KEY_LENGTH
    keys = {key}
    for path in (tree / 'reff_sim' / 'lidar.py', tree / 'reff_reward' / 'graph.py'):
        path.write_text(path.read_text() + '\n')
        keys.add(kernel_cache.source_key(dirs))
    (tree / 'reff_sim' / 'new_module.py').write_text('')
    keys.add(kernel_cache.source_key(dirs))
    assert len(keys) == 4


def test_the_root_is_the_users_choice_or_the_user_cache(tmp_path):
    root = kernel_cache.cache_root
    assert root({'XDG_CACHE_HOME': '/x'}) == os.path.join('/x', 'reff', 'numba')
    assert root({}) == os.path.join(os.path.expanduser('~'), '.cache', 'reff', 'numba')
    assert root({'NUMBA_CACHE_DIR': '/mine'}) == '/mine'
    # Set by a parent's configure(): the parent's root, not a key inside a key.
    ours = {'NUMBA_CACHE_DIR': '/mine/0123', kernel_cache.MARKER: '/mine/0123'}
    assert root(ours) == '/mine'


def test_configure_in_children_and_after_numba(tree, tmp_path):
    env = child_env(tree, tmp_path / 'unused')
    env['NUMBA_CACHE_DIR'] = str(tmp_path / 'mine')
    code = ('import os, subprocess, sys\n'
            'import numba\n'
            'import reff_sim\n'
            'print(reff_sim.KERNEL_CACHE_DIR)\n'
            'print(numba.config.CACHE_DIR)\n'
            "print(subprocess.run([sys.executable, '-c', 'import reff_reward, os; "
            "print(os.environ[\"NUMBA_CACHE_DIR\"])'], capture_output=True, text=True,"
            ' check=True).stdout.strip())\n')
    directory, numba_dir, child_dir = run(tree, env, code)[:3]
    key = kernel_cache.source_key([str(tree / p) for p in kernel_cache.KERNEL_PACKAGES])
    assert directory == str(tmp_path / 'mine' / key)
    assert numba_dir == directory  # numba was imported first and still got it
    assert child_dir == directory
    assert os.path.isdir(directory)
    assert not (tmp_path / 'unused').exists()


def test_prune_removes_only_old_key_directories(tmp_path):
    old = time.time() - (kernel_cache.PRUNE_AFTER_DAYS + 1) * 86400.0
    a, b, c = ('a' * kernel_cache.KEY_LENGTH, 'b' * kernel_cache.KEY_LENGTH,
               'c' * kernel_cache.KEY_LENGTH)
    names = {a: old, b: time.time(), c: old, 'not-a-key': old}
    for name, stamp in names.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / 'x.nbi').write_bytes(b'')
        os.utime(tmp_path / name, (stamp, stamp))
    assert kernel_cache.prune(str(tmp_path), keep=c) == [str(tmp_path / a)]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({b, c, 'not-a-key'})
