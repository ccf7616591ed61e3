"""Shared test helpers. Tests run inside the built workspace (make test)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
FIXTURES = ROOT.parent / 'shared' / 'fixtures' / 'rosbag2'


@pytest.fixture
def cyclic_text() -> str:
    return (CONFIG / 'paper_cyclic.yaml').read_text()


@pytest.fixture
def cyclic_data(cyclic_text: str) -> dict:
    return yaml.safe_load(cyclic_text)


@pytest.fixture(scope='session', autouse=True)
def ros2_daemons(tmp_path_factory):
    """The ros2 subset's discovery daemons of this session live in its own directory and
    are all stopped at its end (none outlives `make test`)."""
    os.environ['FORMATION_ROS2_DAEMON_DIR'] = str(tmp_path_factory.mktemp('ros2-daemons'))
    os.environ['FORMATION_ROS2_DAEMON_IDLE'] = '300'
    yield
    from formation_tools.ros2.daemon import stop_all
    stop_all()
