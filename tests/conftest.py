"""Fixtures shared by the whole suite. Area fixtures live in tests/fixtures/<area>.py."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

# Fixture modules of each area (factories, as LeRobot's tests/fixtures/).
pytest_plugins: list[str] = [
    "tests.fixtures.propose", "tests.fixtures.model", "tests.fixtures.ingest",
    "tests.fixtures.view", "tests.fixtures.sim", "tests.fixtures.rosbag2",
]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def sample_logs_dir() -> Path:
    """The shipped sample demonstrations (MCAP files and labels.csv)."""
    return REPO_ROOT / "sample_logs"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """Vendored reference data (``tests/data``, see its README), e.g. a real rosbag2 bag folder."""
    return REPO_ROOT / "tests" / "data"
