"""Shared test helpers. Tests run inside the built workspace (make test)."""

from __future__ import annotations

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
