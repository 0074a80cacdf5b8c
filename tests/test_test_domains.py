"""The test run's own DDS domains: one per run, and apart per pytest-xdist worker."""

import os
import subprocess
import sys

from conftest import REPO, worker_share
import ros_helpers

PROBE = """
import os
def test_probe():
    with open(os.environ['PROBE_LOG'], 'a') as log:
        log.write(os.environ['PYTEST_XDIST_WORKER'] + ' ' + os.environ['ROS_DOMAIN_ID'] + chr(10))
"""


def test_this_run_and_its_fresh_domains_lie_in_this_workers_share():
    share = worker_share()
    assert int(os.environ['ROS_DOMAIN_ID']) in share or os.environ.get(
        'REFF_TEST_DOMAIN_GIVEN') == os.environ['ROS_DOMAIN_ID']
    fresh = {ros_helpers.fresh_domain() for _ in range(20)}
    ros_helpers.fresh_domains[-20:] = []
    assert fresh <= set(share) and int(os.environ['ROS_DOMAIN_ID']) not in fresh


def _domains(tmp_path, environment):
    """Return each worker's domains over two probe files in a run of two workers."""
    log = tmp_path.parent / f'{tmp_path.name}.domains'
    for k in range(2):
        (tmp_path / f'test_probe_{k}.py').write_text(PROBE)
    for helper in ('conftest.py', 'ros_helpers.py'):
        (tmp_path / helper).write_text((REPO / 'tests' / helper).read_text())
    result = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-n', '2', '-p', 'no:cacheprovider',
         '-o', 'addopts=', str(tmp_path)], cwd=tmp_path, capture_output=True, text=True,
        env=dict(environment, PROBE_LOG=str(log)), timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    seen: dict[str, set[int]] = {}
    for line in log.read_text().splitlines():
        worker, domain = line.split()
        seen.setdefault(worker, set()).add(int(domain))
    log.unlink()
    return seen


def test_two_workers_draw_apart_and_the_users_domain_stays_the_first_workers(tmp_path):
    environment = {k: v for k, v in os.environ.items()
                   if not k.startswith(('REFF_TEST_DOMAIN', 'PYTEST_XDIST', 'ROS_DOMAIN_ID'))}
    seen = _domains(tmp_path, environment)
    # One domain per worker for all its tests, each in its own half of 1-101.
    assert sorted(seen) == ['gw0', 'gw1'] and all(len(d) == 1 for d in seen.values())
    assert [d % 2 for w in ('gw0', 'gw1') for d in seen[w]] == [0, 1]
    given = _domains(tmp_path, dict(environment, ROS_DOMAIN_ID='43'))
    assert given['gw0'] == {43} and given['gw1'] != {43}
