"""Shared test setup: DDS isolated on loopback with a random domain per test run.

Under pytest-xdist (``make test`` runs two workers) each worker draws its domains from
its own share of 1-101 (:func:`worker_share`), so that two workers never meet on one
domain.
"""

import os
from pathlib import Path
import random

import pytest

# Set before anything imports rclpy: every test run gets its own DDS domain on loopback.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

_DRAWN = 'REFF_TEST_DOMAIN_DRAWN'
"""The process (xdist worker id, '' for none) whose domain was drawn here: a worker
inherits its controller's draw, which is not a choice of the user's."""
_GIVEN = 'REFF_TEST_DOMAIN_GIVEN'
"""The domain the user gave, which the other workers' draws keep clear of."""


def worker_share() -> list[int]:
    """Return the domains (of 1-101) this pytest-xdist worker may draw, all if none."""
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    # A worker started in place of a dead one gets the next id (gw2 of 2): the dead one's share.
    index = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:]) % count
    given = int(os.environ.get(_GIVEN) or -1)
    return [d for d in range(1, 102) if d % count == index and d != given]


_worker = os.environ.get('PYTEST_XDIST_WORKER', '')
if 'ROS_DOMAIN_ID' in os.environ and _DRAWN not in os.environ:
    os.environ[_GIVEN] = os.environ['ROS_DOMAIN_ID']
# The user's domain, if any, stays the first worker's; every other draws from its share,
# once (this module may be imported again by the tests).
if not (os.environ.get(_GIVEN) and _worker in ('', 'gw0')) and (
        os.environ.get(_DRAWN) != _worker):
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().choice(worker_share()))
    os.environ[_DRAWN] = _worker

REPO = Path(__file__).resolve().parents[1]
REAL_SCANS = Path(os.environ.get('REAL_SCANS', REPO.parent / 'shared' / 'data' / 'real_scans'))


@pytest.fixture
def real_scans() -> Path:
    """Return the folder of real LiDAR recordings, or skip when it is not beside the repo."""
    if not (REAL_SCANS / 'ccny_scan_tools_demo_ros2' / 'metadata.yaml').is_file():
        pytest.skip(f'real recordings not found at {REAL_SCANS}')
    return REAL_SCANS


@pytest.fixture(autouse=True)
def no_nodes_left(request: pytest.FixtureRequest) -> None:
    """Fail a test that leaves a node of its own, or any on its fresh domain, in the graph."""
    # Imported here: rclpy must not load before ROS_DOMAIN_ID is set above.
    import ros_helpers

    nodes_before = len(ros_helpers.created_nodes)
    executors_before = len(ros_helpers.created_executors)
    domains_before = len(ros_helpers.fresh_domains)
    yield
    made = ros_helpers.created_nodes[nodes_before:]
    fresh = ros_helpers.fresh_domains[domains_before:]
    if not made and not fresh:
        return
    problems = []
    for executor in ros_helpers.created_executors[executors_before:]:
        if not executor._reff_shut:
            problems.append('an executor was not shut down')
            executor.shutdown(timeout_sec=5.0)
    for node in made:
        if not node._reff_destroyed:
            problems.append(f'node {node._reff_name} was not destroyed')
            node.destroy_node()
    names = {n._reff_name for n in made if n._reff_name != 'reff_leak_checker'}
    domains = {n._reff_domain for n in made} | set(fresh)
    for domain in sorted(domains):
        heard = ros_helpers.graph_node_names(domain)
        left = heard if domain in fresh else heard & names
        if left:
            problems.append(f'domain {domain} still lists {", ".join(sorted(left))}')
    if problems:
        pytest.fail(f'{request.node.nodeid} left ROS nodes behind: ' + '; '.join(problems))
