"""The whole suite's collection order and its parallel groups (`make test` runs it on pytest-xdist, a file or a group
to a worker, in the order collected: `-n 2 --dist loadgroup --no-loadscope-reorder`).

Heavy directories come first so that the last files a worker takes are short ones and no worker idles through a
long tail (measured 2026-12-18: the integration, e2e and bench tiers hold 1,070 of the suite's 1,280 test-seconds in
83 tests; the ~1,950 unit tests take under 100 s together). The browser tests form one group, so one worker starts
the e2e stack (models, `neckhead serve`, the simulation service, chromium) once. The order within a file is kept:
module fixtures stay module-wide.
"""

from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

HEAVY_FIRST = (
    "e2e",
    "integration/console",
    "integration/test_demo.py",
    "integration/stack",
    "integration/datagen",
    "integration/simulation",
    "integration/storage",
    "integration/infra",
    "integration/inference",
    "integration",
    "bench",
    "unit/trainer",
    "unit/control",
    "unit/simulation",
    "unit",
)
"""Path prefixes (below tests/), most expensive first; a test takes the first that matches."""


def tier(path: Path) -> int:
    """Where a test file's directory stands in HEAVY_FIRST (past the end: anything not listed)."""
    relative = path.resolve().relative_to(TESTS).as_posix()
    for index, prefix in enumerate(HEAVY_FIRST):
        if relative == prefix or relative.startswith(prefix + "/"):
            return index
    return len(HEAVY_FIRST)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=lambda item: tier(item.path))  # stable: the order within a tier and a file is kept
    for item in items:
        if tier(item.path) == 0:
            item.add_marker(pytest.mark.xdist_group("e2e"))
