"""The ament layout: colcon builds ros_ws, and `ros2 run` would find the executables."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree

import pytest

from conftest import REPO
from ros_helpers import fresh_domain

PACKAGES = ['reff_bags', 'reff_bringup', 'reff_policy', 'reff_reward', 'reff_reward_ros',
            'reff_ros', 'reff_sim']
SOURCE = REPO / 'ros_ws' / 'src'


@pytest.mark.parametrize('package', PACKAGES)
def test_package_layout(package):
    root = SOURCE / package
    manifest = ElementTree.parse(root / 'package.xml').getroot()
    assert manifest.tag == 'package' and manifest.get('format') == '3'
    assert manifest.findtext('name') == package
    assert manifest.find('export/build_type').text == 'ament_python'
    assert (root / 'resource' / package).is_file()
    assert (root / package / '__init__.py').is_file()
    assert (root / package / 'py.typed').is_file()
    assert f'install_scripts=$base/lib/{package}' in (root / 'setup.cfg').read_text()


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp('colcon')
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ, PATH=f'{bin_dir}{os.pathsep}{os.environ["PATH"]}')
    result = subprocess.run(
        [str(bin_dir / 'colcon'), '--log-base', str(base / 'log'), 'build',
         '--base-paths', str(SOURCE), '--build-base', str(base / 'build'),
         '--install-base', str(base / 'install')],
        cwd=base, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return base / 'install'


def test_colcon_installs_every_package(colcon_install):
    for package in PACKAGES:
        assert (colcon_install / package / 'share' / package / 'package.xml').is_file()
        marker = colcon_install / package / 'share/ament_index/resource_index/packages'
        assert (marker / package).is_file()


def test_colcon_installs_the_launch_file_and_the_parameter_files(colcon_install):
    # Where `ros2 launch reff_bringup reff_stack.launch.py` and $(find-pkg-share) look.
    share = colcon_install / 'reff_bringup' / 'share' / 'reff_bringup'
    assert (share / 'launch' / 'reff_stack.launch.py').is_file()
    assert {p.name for p in (share / 'params').glob('*.yaml')} == {'real_robot.yaml', 'sim.yaml'}


def test_installed_executable_is_where_ros2_run_looks(colcon_install):
    from ament_index_python.packages import get_package_prefix

    sites = [next((colcon_install / p / 'lib').glob('python3*/site-packages'))
             for p in ('reff_bags', 'reff_reward')]
    site = sites[1]
    env = dict(os.environ, AMENT_PREFIX_PATH=str(colcon_install / 'reff_bags'),
               PYTHONPATH=os.pathsep.join(str(s) for s in sites))
    old = os.environ.get('AMENT_PREFIX_PATH')
    os.environ['AMENT_PREFIX_PATH'] = env['AMENT_PREFIX_PATH']
    try:
        prefix = Path(get_package_prefix('reff_bags'))
    finally:
        if old is None:
            del os.environ['AMENT_PREFIX_PATH']
        else:
            os.environ['AMENT_PREFIX_PATH'] = old
    executable = prefix / 'lib' / 'reff_bags' / 'reff_scan_trace'
    assert os.access(executable, os.X_OK)
    result = subprocess.run([str(executable), '--help'], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'usage: reff_scan_trace' in result.stdout
    where = subprocess.run(
        [sys.executable, '-c', 'import reff_reward; print(reff_reward.__file__)'],
        env=env, capture_output=True, text=True, timeout=60)
    assert where.stdout.strip().startswith(str(site))


def installed_env(install: Path) -> dict[str, str]:
    """Return an environment that uses only the colcon install's packages."""
    sites = [str(next((install / p / 'lib').glob('python3*/site-packages'))) for p in PACKAGES]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(sites),
                AMENT_PREFIX_PATH=os.pathsep.join(str(install / p) for p in PACKAGES),
                ROS_DOMAIN_ID=str(fresh_domain()))


@pytest.mark.parametrize('package, executable, banner', [
    ('reff_sim', 'sim_node', 'navigation1 seed 0'),
    ('reff_reward_ros', 'reward_node', 'listening on scan/'),
    ('reff_bags', 'recorder_node', "recording the stack's topics"),
])
def test_installed_nodes_start_and_stop_cleanly(colcon_install, package, executable, banner):
    path = colcon_install / package / 'lib' / package / executable
    process = subprocess.Popen([str(path)], env=installed_env(colcon_install),
                               cwd=colcon_install.parent,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # Wait for the node's start-up line (the first start compiles its kernels).
    lines = []
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and process.poll() is None:
        line = process.stdout.readline()
        lines.append(line)
        if banner in line:
            break
    assert process.poll() is None, ''.join(lines)
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, ''.join(lines) + output
    assert any(banner in line for line in lines)


def test_installed_stack_runs_and_stops(colcon_install):
    path = colcon_install / 'reff_bringup' / 'lib' / 'reff_bringup' / 'reff_stack'
    result = subprocess.run([str(path), '--duration', '8'], env=installed_env(colcon_install),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in result.stdout
