"""Fixtures for the biomech unit tests: the anatomy table as a dict a test may edit."""

from __future__ import annotations

import copy
import tomllib
from typing import Any

import pytest

from neckhead.biomech.anatomy import default_table_path


@pytest.fixture(scope="session")
def _raw_table() -> dict[str, Any]:
    return tomllib.loads(default_table_path().read_text())


@pytest.fixture
def raw_table(_raw_table: dict[str, Any]) -> dict[str, Any]:
    """The parsed neck72 TOML as a fresh dict that a test may edit."""
    return copy.deepcopy(_raw_table)
