"""Evaluate a controller on a scenario: the metrics file of docs/architecture.md §4 and a plot of the run.

Metrics (`head_error_deg`, `gaze_error_deg`: rms/p95/max; `collapsed`; `realtime_factor`; `controller`) plus what
a reader needs to judge step and face scenarios: the settle time of each gaze step (the head error falls under
`settle_deg` and stays there until the next step), the hold error outside the steps' transients, and the dominant
facial expression in each expected window. Statistics cover the run up to its end or its collapse; a collapsed
run reports its time and reason. No NaN ever reaches the file: an empty statistic is null.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from neckhead.biomech.model import NeckModel
from neckhead.simulation.face import EXPRESSIONS
from neckhead.simulation.loop import ClosedLoop, LoopSettings, Rollout, VoluntaryController
from neckhead.simulation.scenario import Scenario

SETTLE_DEG = 5.0
STEP_TRANSIENT_S = 0.5
"""Ticks this long after a gaze step are left out of the hold error (a step's RMS is dominated by the step)."""


class ErrorStats(TypedDict):
    """An error's statistics over the run (degrees); null when no tick had a finite value."""

    rms: float | None
    p95: float | None
    max: float | None


class StepsReport(TypedDict):
    count: int
    times_s: list[float]
    settle_s: list[float | None]
    settle_deg: float
    max_settle_s: float | None
    all_settled: bool


class FaceWindow(TypedDict):
    t0_s: float
    t1_s: float
    expected: str
    share: float
    dominant: str


class ShoulderRange(TypedDict):
    pitch_min: float | None
    pitch_max: float | None
    roll_min: float | None
    roll_max: float | None


class EvalMetrics(TypedDict):
    """The metrics file of `neckhead eval` (one run of one controller on one scenario), key for key."""

    scenario: str
    duration_s: float
    simulated_s: float
    head_error_deg: ErrorStats
    gaze_error_deg: ErrorStats
    gaze_error_all_ticks_deg: ErrorStats
    hold_head_error_deg: ErrorStats
    steps: StepsReport
    face: list[FaceWindow]
    shoulders_deg: ShoulderRange
    collapsed: bool
    collapse_time_s: float | None
    collapse_reason: str | None
    realtime_factor: float
    wall_s: float
    controller: dict[str, Any]
    """The controller's `describe()` (name, kind, arch, ...)."""
    loop: dict[str, Any]
    """The loop settings of the run (`LoopSettings.to_dict()`)."""


def _stats(values: np.ndarray) -> ErrorStats:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {"rms": None, "p95": None, "max": None}
    return {"rms": float(np.sqrt(np.mean(v**2))), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def settle_times(
    t_s: np.ndarray, error_deg: np.ndarray, steps_s: tuple[float, ...], end_s: float, settle_deg: float = SETTLE_DEG
) -> list[float | None]:
    """Per step: seconds until the error is below `settle_deg` for good (until the next step); None if never."""
    out: list[float | None] = []
    if not steps_s:
        return out
    bounds = [*steps_s[1:], end_s]
    for start, stop in zip(steps_s, bounds, strict=True):
        window = (t_s >= start) & (t_s < stop)
        idx = np.flatnonzero(window)
        if idx.size == 0:
            out.append(None)
            continue
        above = np.flatnonzero(error_deg[idx] >= settle_deg)
        if above.size == 0:
            out.append(0.0)
        elif above[-1] == idx.size - 1:
            out.append(None)
        else:
            out.append(float(t_s[idx[above[-1] + 1]] - start))
    return out


def rollout_metrics(rollout: Rollout, scenario: Scenario) -> EvalMetrics:
    """The metrics file's content for one run."""
    t, head, gaze = rollout.t_s, rollout.head_error_deg, rollout.gaze_error_deg
    steps = tuple(s for s in scenario.gaze_steps_s() if s < rollout.sim_s)
    transient = np.zeros(t.shape, dtype=bool)
    for s in steps:
        transient |= (t >= s) & (t < s + STEP_TRANSIENT_S)
    settle = settle_times(t, head, steps, rollout.sim_s + 1e-9)
    settled = [s for s in settle if s is not None]
    face: list[FaceWindow] = []
    for t0, t1, want in scenario.expect_expressions:
        window = (t >= t0) & (t < t1)
        if not window.any():
            continue
        dominant = np.asarray(EXPRESSIONS)[np.argmax(rollout.face[window], axis=1)]
        share = float(np.mean(dominant == want))
        face.append(
            {
                "t0_s": t0,
                "t1_s": t1,
                "expected": want,
                "share": share,
                "dominant": max(set(dominant.tolist()), key=dominant.tolist().count),
            }
        )
    wall = max(rollout.wall_s, 1e-9)
    return {
        "scenario": scenario.name,
        "duration_s": scenario.duration_s,
        "simulated_s": rollout.sim_s,
        "head_error_deg": _stats(head),
        "gaze_error_deg": _stats(gaze[~rollout.saccade]),
        "gaze_error_all_ticks_deg": _stats(gaze),
        "hold_head_error_deg": _stats(head[~transient]),
        "steps": {
            "count": len(steps),
            "times_s": list(steps),
            "settle_s": settle,
            "settle_deg": SETTLE_DEG,
            "max_settle_s": max(settled) if len(settled) == len(settle) and settled else None,
            "all_settled": all(s is not None for s in settle),
        },
        "face": face,
        "shoulders_deg": {
            "pitch_min": _finite_or_none(np.min(rollout.shoulder_deg[:, 0])),
            "pitch_max": _finite_or_none(np.max(rollout.shoulder_deg[:, 0])),
            "roll_min": _finite_or_none(np.min(rollout.shoulder_deg[:, 1])),
            "roll_max": _finite_or_none(np.max(rollout.shoulder_deg[:, 1])),
        },
        "collapsed": rollout.collapsed,
        "collapse_time_s": rollout.collapse_time_s,
        "collapse_reason": rollout.collapse_reason or None,
        "realtime_factor": rollout.sim_s / wall,
        "wall_s": rollout.wall_s,
        "controller": rollout.controller,
        "loop": rollout.settings.to_dict(),
    }


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def loop_settings_for(
    controller: VoluntaryController, settings: LoopSettings, scenario: Scenario, setpoint: str | None = None
) -> LoopSettings:
    """The scenario's physics step if it names one, and the controller's preferred setpoint unless one is given."""
    changes: dict[str, Any] = {}
    if scenario.dt_s is not None:
        changes["physics_dt_s"] = scenario.dt_s
    preferred = getattr(controller, "preferred_setpoint", None)
    if setpoint is not None:
        changes["setpoint"] = setpoint
    elif preferred is not None:
        changes["setpoint"] = preferred
    return replace(settings, **changes) if changes else settings


def evaluate(
    model: NeckModel,
    controller: VoluntaryController,
    scenario: Scenario,
    settings: LoopSettings,
) -> tuple[dict[str, Any], Rollout]:
    """Run the scenario once and compute its metrics: an `EvalMetrics` as a plain dict, since callers extend the
    record (bench sim adds its label and series); `rollout_metrics` gives it typed."""
    loop = ClosedLoop(model, controller, settings)
    rollout = loop.run(scenario)
    metrics: dict[str, Any] = {**rollout_metrics(rollout, scenario)}
    return metrics, rollout


def plot_rollout(rollout: Rollout, metrics: EvalMetrics | Mapping[str, Any], path: Path) -> None:
    """Head and gaze error, and the shoulder angles, over time (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = rollout.t_s
    ax1.plot(t, rollout.head_error_deg, label="head error", lw=1.2)
    ax1.plot(t, rollout.gaze_error_deg, label="gaze error", lw=0.8, alpha=0.8)
    for s in metrics["steps"]["times_s"]:
        ax1.axvline(s, color="0.7", lw=0.6, ls=":")
    if rollout.collapsed and rollout.collapse_time_s is not None:
        ax1.axvline(rollout.collapse_time_s, color="red", lw=1.0, label="collapsed")
    ax1.set_ylabel("error (deg)")
    he = metrics["head_error_deg"]
    rms = f"{he['rms']:.2f}" if he["rms"] is not None else "n/a"
    ax1.set_title(
        f"{metrics['scenario']} — {metrics['controller'].get('name', '?')}: head error RMS {rms} deg"
        + (" (collapsed)" if rollout.collapsed else "")
    )
    ax1.legend(loc="upper right")
    ax1.grid(alpha=0.3)
    ax2.plot(t, rollout.shoulder_deg[:, 0], label="shoulder pitch")
    ax2.plot(t, rollout.shoulder_deg[:, 1], label="shoulder roll")
    ax2.set_ylabel("shoulders (deg)")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper right")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
