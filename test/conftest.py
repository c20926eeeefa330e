"""Shared fixtures: DDS on loopback for anything that starts rclpy, paths to data."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '57')
os.environ.setdefault('MPLBACKEND', 'Agg')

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
