"""Style gate: flake8 with the ament_flake8 configuration over the repo."""

import subprocess
import sys

import pytest

from conftest import REPO


@pytest.mark.linter
def test_flake8():
    result = subprocess.run([sys.executable, '-m', 'flake8'], cwd=REPO, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
def test_flake8_plugins_are_active():
    result = subprocess.run([sys.executable, '-m', 'flake8', '--version'], capture_output=True,
                            text=True, timeout=60)
    for plugin in ('flake8-quotes', 'flake8_import_order', 'flake8-builtins', 'flake8-docstrings',
                   'flake8-comprehensions'):
        assert plugin in result.stdout, result.stdout
