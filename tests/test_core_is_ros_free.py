"""The reward core must import without rclpy, and no node may import another node."""

import ast
from pathlib import Path
import pkgutil
import subprocess
import sys

from conftest import REPO
import reff_reward

CORE = sorted(f'reff_reward.{m.name}' for m in pkgutil.iter_modules(reff_reward.__path__))
NODES = {path.stem: path for path in (REPO / 'ros_ws' / 'src').glob('*/*/*_node.py')}


def test_core_modules_do_not_import_rclpy():
    assert 'reff_reward.graph' in CORE and len(CORE) >= 10, CORE
    code = ('import sys\n'
            + ''.join(f'import {name}\n' for name in CORE)
            + "leaked = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')\n"
            + 'assert not leaked, leaked\n'
            + "print('ok')\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'


def imported_modules(path: Path) -> set[str]:
    """Return every module ``path`` imports, at any depth of its code."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f'{node.module}.{alias.name}' for alias in node.names)
    return names


def test_no_node_imports_another_node():
    assert {'sim_node', 'reward_node', 'policy_node', 'recorder_node',
            'player_node'} <= NODES.keys()
    for name, path in NODES.items():
        others = {n for n in NODES if n != name}
        bad = sorted(m for m in imported_modules(path) if m.split('.')[-1] in others)
        assert not bad, f'{path.relative_to(REPO)} imports {bad}'


def test_the_node_import_check_sees_a_node_import(tmp_path):
    # The check above must be able to fail: an import of a node, at any depth, is found.
    source = tmp_path / 'policy_node.py'
    source.write_text('def f():\n    from reff_sim.sim_node import X\n')
    assert 'reff_sim.sim_node' in imported_modules(source)
