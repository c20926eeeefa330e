"""Shared fixtures: DDS on loopback for anything that starts rclpy, the ``ros`` context, paths."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before anything starts rclpy
os.environ.setdefault('ROS_DOMAIN_ID', '57')
os.environ.setdefault('MPLBACKEND', 'Agg')

import pytest  # noqa: E402

from node_support import Ros  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
BAGS = ROOT.parent / 'shared' / 'bags'


@pytest.fixture
def paper_params():
    """Read the paper's simulation parameters (section V.A) from config/paper_sim.yaml."""
    from circumnav_ros import config
    return config.load(CONFIG / 'paper_sim.yaml')[0]


@pytest.fixture
def paper_scenario():
    """Read the paper's start (1.3, 0.25) m, 25 deg, 1 kHz."""
    from circumnav_ros import config
    return config.load(CONFIG / 'paper_sim.yaml')[1]


@pytest.fixture(name='ros')
def ros_context() -> Iterator[Ros]:
    """Yield a private rclpy Context with an executor; shut down afterwards."""
    env = Ros()
    try:
        yield env
    finally:
        env.close()
