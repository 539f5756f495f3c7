"""`neckhead bench tone`: a standard push on the skull at muscle tone 0, 0.5 and 1 (issue 16 §2).

The head holds a still target straight ahead at eye height (level shoulders) for `hold_s`, then a force along a
world axis acts on the skull's centre of mass (MuJoCo `xfrc_applied`) for `push_s`: an impulse of `impulse_ns`
N·s (default 2 N·s over 20 ms, 100 N: a firm shove; the head alone is ≈4.5 kg). The voluntary controller (the
oracle, i.e. the tone-aware static optimum of the desired pose, or a network) and the stretch reflex (kp 50, kd 2)
then bring the head back. Measured per (controller, direction, tone):

* peak deflection: the largest angle between the skull's orientation and its orientation at the push's onset;
* time to recover: from the onset until the deflection stays within `recover_deg` (1°) for the rest of the run;
* effort: the mean activation of all muscles while holding before the push, and over the second after it.

"forward" pushes the back of the head toward the face (+x), "backward" the face (−x), "left" the right side
(+y). The standard push, on which the target is judged, is "forward"; the others are reported beside it.

Acceptance: tone 1 at least halves tone 0's peak deflection on the standard push (per controller); tone 0
reproduces today: the standard push at tone 0 is bit-identical to the same run from a scenario without tone keys;
nothing collapses; every push is recovered from within the run.
"""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from neckhead.bench.report import check, check_all, fmt, verdict
from neckhead.biomech.frames import quat_angle
from neckhead.biomech.model import NeckModel
from neckhead.biomech.tone import TONE_ACTIVATION, check_tone
from neckhead.simulation.loop import ClosedLoop, LoopSettings, Observation, VoluntaryController
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, Scenario, parse_scenario

DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0),
    "backward": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
}
STANDARD_DIRECTION = "forward"
TARGET_DISTANCE_M = 1.0
SERIES_EVERY_STEPS = 2


@dataclass(frozen=True)
class ToneBenchConfig:
    """The push test's settings; saved in the JSON."""

    tones: tuple[float, ...] = (0.0, 0.5, 1.0)
    impulse_ns: float = 2.0
    push_s: float = 0.02
    directions: tuple[str, ...] = ("forward", "backward", "left")
    hold_s: float = 0.5
    after_s: float = 2.0
    recover_deg: float = 1.0
    controllers: tuple[tuple[str, str], ...] = (("oracle", "oracle"),)
    """(label, spec) pairs for `neckhead.control.controllers.build_controller`."""
    loop: LoopSettings = field(default_factory=LoopSettings)
    plot: Path | None = None

    def __post_init__(self) -> None:
        if not self.tones or 0.0 not in self.tones or 1.0 not in self.tones:
            raise ValueError("tones must include 0 and 1 (the acceptance compares them)")
        for tone in self.tones:
            check_tone(tone, "each tone")
        for name, value in (("impulse_ns", self.impulse_ns), ("push_s", self.push_s), ("after_s", self.after_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0.1):
            raise ValueError(f"hold_s must be at least 0.1 s (the head settles first), got {self.hold_s}")
        if not (math.isfinite(self.recover_deg) and self.recover_deg > 0):
            raise ValueError(f"recover_deg must be positive, got {self.recover_deg}")
        if self.push_s < self.loop.physics_dt_s:
            raise ValueError(f"push_s {self.push_s} is shorter than one physics step ({self.loop.physics_dt_s} s)")
        unknown = [d for d in self.directions if d not in DIRECTIONS]
        if unknown or STANDARD_DIRECTION not in self.directions:
            raise ValueError(f"directions must be among {', '.join(DIRECTIONS)} and include {STANDARD_DIRECTION!r}")
        if not self.controllers:
            raise ValueError("at least one controller")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["plot"] = None if self.plot is None else str(self.plot)
        d["controllers"] = [list(c) for c in self.controllers]
        return d


def push_scenario(cfg: ToneBenchConfig, tone: float | None) -> Scenario:
    """A still target straight ahead at eye height; tone None: a scenario without tone keys (today's)."""
    target = EYE_MIDPOINT_NEUTRAL_M + np.array([TARGET_DISTANCE_M, 0.0, 0.0])
    obj: dict[str, Any] = {
        "name": "push",
        "duration_s": cfg.hold_s + cfg.push_s + cfg.after_s,
        "target": {"keys": [[0.0, *target.tolist()]]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
    }
    if tone is not None:
        obj["tone"] = {"keys": [[0.0, tone]]}
    return parse_scenario(obj, "bench tone")


class _Push:
    """The loop's step hook: applies the push for [t0, t0 + push_s) and samples the skull's deflection."""

    def __init__(self, model: NeckModel, cfg: ToneBenchConfig, direction: str, dt_s: float) -> None:
        self.head = model.head_body_id
        self.t0 = cfg.hold_s
        self.t1 = cfg.hold_s + cfg.push_s
        self.force = np.asarray(DIRECTIONS[direction]) * (cfg.impulse_ns / cfg.push_s)
        self.eps = 0.25 * dt_s
        self.ref: np.ndarray | None = None
        self.t: list[float] = []
        self.deflection_deg: list[float] = []

    def __call__(self, d: mujoco.MjData, t_s: float) -> None:
        """After the step ending at t_s: set the force of the next step, record the deflection."""
        if self.ref is None and t_s >= self.t0 - self.eps:
            self.ref = d.xquat[self.head].copy()
        pushing = self.t0 - self.eps <= t_s < self.t1 - self.eps
        d.xfrc_applied[self.head, :3] = self.force if pushing else 0.0
        if self.ref is not None:
            self.t.append(t_s - self.t0)
            self.deflection_deg.append(math.degrees(quat_angle(d.xquat[self.head], self.ref)))


def push_once(
    model: NeckModel, controller: VoluntaryController, cfg: ToneBenchConfig, direction: str, tone: float | None
) -> dict[str, Any]:
    """One push: the figures of the module docstring, plus the raw series (for the plot and the tone-0 check)."""
    from neckhead.control.evaluate import loop_settings_for

    scenario = push_scenario(cfg, tone)
    loop = ClosedLoop(model, controller, loop_settings_for(controller, cfg.loop, scenario))
    push = _Push(model, cfg, direction, loop.settings.physics_dt_s)
    loop.step_hook = push
    t0 = time.perf_counter()
    rollout = loop.run(scenario)
    wall = time.perf_counter() - t0
    t = np.asarray(push.t)
    defl = np.asarray(push.deflection_deg)
    tick_t = rollout.t_s
    act = rollout.activations.mean(axis=1)
    hold = (tick_t > 0.5 * cfg.hold_s) & (tick_t <= cfg.hold_s + 1e-9)
    response = (tick_t > cfg.hold_s) & (tick_t <= cfg.hold_s + 1.0 + 1e-9)
    outside = np.flatnonzero(defl > cfg.recover_deg)
    recovered = not rollout.collapsed and (outside.size == 0 or outside[-1] < len(defl) - 1)
    recover_s = (0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, len(t) - 1)])) if recovered else None
    peak = int(np.argmax(defl)) if defl.size else 0
    return {
        "direction": direction,
        "tone": 0.0 if tone is None else tone,
        "tone_keys": tone is not None,
        "peak_deflection_deg": float(defl[peak]) if defl.size else None,
        "time_to_peak_s": float(t[peak]) if defl.size else None,
        "recover_s": recover_s,
        "final_deflection_deg": float(defl[-1]) if defl.size else None,
        "mean_activation_hold": float(act[hold].mean()) if hold.any() else None,
        "mean_activation_response": float(act[response].mean()) if response.any() else None,
        "collapsed": rollout.collapsed,
        "collapse_reason": rollout.collapse_reason,
        "realtime_factor": float(rollout.sim_s / wall) if wall > 0 else None,
        "_series": (t, defl, rollout.activations),
    }


class _LabelInside:
    """A controller's command, except inside [lo, hi) s after the push's onset where the oracle's label is commanded:
    which part of the response a learned controller's error matters in (`command_trace`)."""

    def __init__(self, inner: VoluntaryController, onset_s: float, window_s: tuple[float, float]) -> None:
        self.inner, self.onset_s, self.window_s = inner, onset_s, window_s
        self.name = f"{inner.name} (label inside {window_s[0]:g}-{window_s[1]:g} s)"

    def reset(self) -> None:
        self.inner.reset()

    def activations(self, obs: Observation) -> np.ndarray:
        lo, hi = self.window_s
        if lo - 1e-9 <= obs.t_s - self.onset_s < hi - 1e-9:
            return obs.static_optimum()
        return self.inner.activations(obs)

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "label_inside_s": list(self.window_s)}


def command_trace(
    model: NeckModel,
    controller: VoluntaryController,
    cfg: ToneBenchConfig,
    direction: str,
    tone: float,
    label_window_s: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """One push with, at every control tick, the controller's command beside the oracle's label (the tone-aware
    static optimum of the desired pose) and the activations it was fed: where a learned controller departs.

    With `label_window_s` (lo, hi) the label is commanded instead inside [lo, hi) s after the onset: the peak then
    says whether the error in that window is what costs the deflection. Arrays per tick (t_s from the onset).
    """
    from neckhead.control.evaluate import loop_settings_for

    driver: VoluntaryController = (
        controller if label_window_s is None else _LabelInside(controller, cfg.hold_s, label_window_s)
    )
    scenario = push_scenario(cfg, tone)
    loop = ClosedLoop(model, driver, loop_settings_for(controller, cfg.loop, scenario))
    push = _Push(model, cfg, direction, loop.settings.physics_dt_s)
    loop.step_hook = push
    rollout = loop.run(scenario, label=True)
    obs = rollout.observations
    defl = np.asarray(push.deflection_deg)
    return {
        "t_s": np.array([o.t_s for o in obs]) - cfg.hold_s,
        "command": np.array([driver.activations(o) for o in obs]),
        "label": np.asarray(rollout.labels),
        "fed": np.array([o.activations for o in obs]),
        "peak_deflection_deg": float(defl.max()) if defl.size else None,
        "deflection_deg": defl,
    }


def acceptance(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The issue's checks on this run's rows (pure); `not measured` when the rows a check needs are missing."""
    std = [r for r in rows if r["direction"] == STANDARD_DIRECTION and r["tone_keys"]]
    by = {(r["controller"], r["tone"]): r for r in std}
    halving = []
    for label in sorted({r["controller"] for r in std}):
        relaxed, tense = by.get((label, 0.0)), by.get((label, 1.0))
        if relaxed is None or tense is None:
            continue
        p0, p1 = relaxed["peak_deflection_deg"], tense["peak_deflection_deg"]
        ratio = p1 / p0 if p0 and p1 is not None else None
        halving.append(
            {
                "controller": label,
                "tone0_deg": p0,
                "tone1_deg": p1,
                "ratio": ratio,
                "pass": ratio is not None and ratio <= 0.5,
            }
        )
    identical = [
        {"controller": r["controller"], "pass": bool(r["identical_to_no_tone_keys"])}
        for r in std
        if r["tone"] == 0.0 and "identical_to_no_tone_keys" in r
    ]
    toned = [r for r in rows if r["tone_keys"]]
    checks: dict[str, Any] = {
        "tone1_halves_peak_deflection": check_all(halving, rows=halving, target="ratio <= 0.5"),
        "tone0_reproduces_today": check_all(identical, rows=identical),
        "never_collapses": check(
            not any(r["collapsed"] for r in rows) if rows else None,
            collapsed=[f"{r['controller']} {r['direction']} tone {r['tone']}" for r in rows if r["collapsed"]],
        ),
        "every_push_recovered": check(
            all(r["recover_s"] is not None for r in toned) if toned else None,
            not_recovered=[
                f"{r['controller']} {r['direction']} tone {r['tone']}" for r in toned if r["recover_s"] is None
            ],
        ),
    }
    checks["verdict"] = verdict(c for c in checks.values() if isinstance(c, dict))
    return checks


def table_markdown(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| controller | push | tone | peak deflection (°) | vs tone 0 | time to peak (s) | recover to 1° (s) | "
        "mean activation: hold / response |",
        "|---|---|---|---|---|---|---|---|",
    ]
    base = {(r["controller"], r["direction"]): r["peak_deflection_deg"] for r in rows if r["tone"] == 0.0}
    for r in rows:
        if not r["tone_keys"]:
            continue
        p0 = base.get((r["controller"], r["direction"]))
        ratio = r["peak_deflection_deg"] / p0 if p0 and r["peak_deflection_deg"] is not None else None
        lines.append(
            f"| {r['controller']} | {r['direction']} | {r['tone']:g} | {fmt(r['peak_deflection_deg'])} | "
            f"{fmt(ratio)}× | {fmt(r['time_to_peak_s'], 3)} | {fmt(r['recover_s'], 3)} | "
            f"{fmt(r['mean_activation_hold'], 3)} / {fmt(r['mean_activation_response'], 3)} |"
        )
    return "\n".join(lines)


def run_tone_bench(model: NeckModel, cfg: ToneBenchConfig, progress: Any = print) -> dict[str, Any]:
    """Every (controller, direction, tone) push, the tone-0 reproduction run, the checks, the table, the plot."""
    from neckhead.control.controllers import build_controller

    t_start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    series: dict[str, Any] = {}
    for label, spec in cfg.controllers:
        controller = build_controller(spec, model)
        for direction in cfg.directions:
            for tone in cfg.tones:
                row = {"controller": label, **push_once(model, controller, cfg, direction, tone)}
                if direction == STANDARD_DIRECTION and tone == 0.0:
                    today = push_once(model, controller, cfg, direction, None)
                    row["identical_to_no_tone_keys"] = bool(
                        np.array_equal(row["_series"][1], today["_series"][1])
                        and np.array_equal(row["_series"][2], today["_series"][2])
                    )
                series[f"{label}|{direction}|{tone:g}"] = row.pop("_series")
                rows.append(row)
                progress(
                    f"  {label:>10} {direction:>8} tone {tone:<4g} peak {fmt(row['peak_deflection_deg'])}°, "
                    f"recover {fmt(row['recover_s'], 3)} s, effort {fmt(row['mean_activation_hold'], 3)}"
                )
    checks = acceptance(rows)
    result: dict[str, Any] = {
        "bench": "tone",
        "model": model.name,
        "config": cfg.to_dict(),
        "tone_activation": TONE_ACTIVATION,
        "rows": rows,
        "table_markdown": table_markdown(rows),
        "acceptance": checks,
        "wall_s": time.perf_counter() - t_start,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg": list(os.getloadavg())},
    }
    if cfg.plot is not None:
        from neckhead.bench.plots import plot_tone

        plot_tone(result, series, cfg.plot)
        result["plot"] = str(cfg.plot)
    return result
