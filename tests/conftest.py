"""Shared test setup: DDS isolated on loopback with a random domain per test run."""

import os
from pathlib import Path
import random

import pytest

# Set before anything imports rclpy: every test run gets its own DDS domain on loopback.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 101)))

REPO = Path(__file__).resolve().parents[1]
REAL_SCANS = Path(os.environ.get('REAL_SCANS', REPO.parent / 'shared' / 'data' / 'real_scans'))


@pytest.fixture
def real_scans() -> Path:
    """Return the folder of real LiDAR recordings, or skip when it is not beside the repo."""
    if not (REAL_SCANS / 'ccny_scan_tools_demo_ros2' / 'metadata.yaml').is_file():
        pytest.skip(f'real recordings not found at {REAL_SCANS}')
    return REAL_SCANS
