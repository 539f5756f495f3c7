"""What every bench reports the same way: one number formatter, acceptance checks with three outcomes, and the
spread of a figure over repeated runs.

A check is `pass`, `fail` or `not measured`. "Not measured" (no rows to judge: the controller, scenario or phase the
check needs was not in the run) is never counted as a pass, and a verdict over required checks is `pass` only when
every one of them passed: a run that measured nothing cannot pass.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np

Status = Literal["pass", "fail", "not measured"]
PASS: Status = "pass"
FAIL: Status = "fail"
NOT_MEASURED: Status = "not measured"


def fmt(x: Any, digits: int = 2) -> str:
    """A figure for a table or a log line: `–` for None, yes/no for booleans, fixed digits otherwise."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.{digits}f}"


def check(ok: bool | None, **figures: Any) -> dict[str, Any]:
    """A check's JSON: `status`, `pass` (true only for a pass) and the figures behind it. `ok=None`: not measured."""
    status: Status = NOT_MEASURED if ok is None else PASS if ok else FAIL
    return {"status": status, "pass": status == PASS, **figures}


def check_all(items: Sequence[Mapping[str, Any]], **figures: Any) -> dict[str, Any]:
    """A check over rows that each carry `pass`: not measured when there are none, else pass iff all pass."""
    return check(all(bool(i["pass"]) for i in items) if items else None, **figures)


def verdict(checks: Iterable[Mapping[str, Any]]) -> Status:
    """`fail` if any check failed, else `not measured` if any was not measured (or there were none), else `pass`."""
    statuses = [c["status"] for c in checks]
    if FAIL in statuses:
        return FAIL
    if not statuses or NOT_MEASURED in statuses:
        return NOT_MEASURED
    return PASS


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """Median, min, max, p25 and p75 of one figure over N runs (runs that did not measure it are left out and
    counted), and every run's value."""
    got = np.asarray([v for v in values if v is not None], dtype=np.float64)
    out: dict[str, Any] = {"runs": len(values), "measured_runs": int(got.size), "values": list(values)}
    if got.size:
        out.update(
            {
                "median": float(np.median(got)),
                "min": float(got.min()),
                "max": float(got.max()),
                "p25": float(np.percentile(got, 25)),
                "p75": float(np.percentile(got, 75)),
            }
        )
    else:
        out.update({"median": None, "min": None, "max": None, "p25": None, "p75": None})
    return out
