"""`neckhead bench tone`: a standard push on the skull at muscle tone 0, 0.5 and 1 (issue 16 §2).

The head holds a still target straight ahead at eye height (level shoulders) for `hold_s`, then a force along a
world axis acts on the skull's centre of mass (MuJoCo `xfrc_applied`) for `push_s`: an impulse of `impulse_ns`
N·s (default 2 N·s over 20 ms, 100 N: a firm shove; the head alone is ≈4.5 kg). The voluntary controller (the
oracle, i.e. the tone-aware static optimum of the desired pose, or a network) and the stretch reflex (kp 50, kd 2)
then bring the head back. Measured per (controller, direction, tone):

* peak deflection: the largest angle between the skull's orientation and its orientation at the push's onset;
* time to recover: from the onset until the deflection stays within `recover_deg` (1°) for the rest of the run;
* effort: the mean activation of all muscles while holding before the push, and over the second after it;
* sway after the push: of the head's yaw and pitch over the run's last second (`sway`; `TAIL_SWAY_S`).

And per (controller, tone), a hold without a push for `sway_hold_s`: the sway of the head's yaw and pitch from
`sway_from_s` on (`hold_sway`), peak-to-peak and RMS about their mean and the dominant frequency. A network that
holds its pose still sways no more than the oracle; one whose command fights its own fed-back activations does.

"forward" pushes the back of the head toward the face (+x), "backward" the face (−x), "left" the right side
(+y). The standard push, on which the target is judged, is "forward"; the others are reported beside it.

Acceptance: tone 1 at least halves tone 0's peak deflection on the standard push (per controller); tone 0
reproduces today: the standard push at tone 0 is bit-identical to the same run from a scenario without tone keys;
nothing collapses; every push is recovered from within the run; every controller holds still (peak-to-peak sway
at most HOLD_SWAY_MAX_DEG at every tone, holding and in each push's last second).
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
HOLD_SWAY_MAX_DEG = 0.2
"""The `holds_still` check: peak-to-peak sway of the head's yaw or pitch while holding (the oracle's: ~0.02°)."""
TAIL_SWAY_S = 1.0
"""A push's sway is measured over the run's last this many seconds, or its last half when `after_s` is shorter."""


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
    sway_hold_s: float = 4.0
    """The hold without a push (`hold_once`): its length, and where its sway window starts."""
    sway_from_s: float = 1.0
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
        if not (math.isfinite(self.sway_from_s) and 0.0 <= self.sway_from_s <= self.sway_hold_s - 0.5):
            raise ValueError(
                f"sway_from_s must be in [0, sway_hold_s - 0.5] (a window of 0.5 s at least), got "
                f"{self.sway_from_s} with sway_hold_s {self.sway_hold_s}"
            )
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


def sway(t_s: np.ndarray, angles_deg: np.ndarray, from_s: float) -> dict[str, Any]:
    """How much the head moves while it should hold still, from `from_s` on: (n,) times and (n, k) angles (yaw,
    pitch).

    `peak_to_peak_deg`: the largest range of one angle; `rms_deg`: the RMS distance from the mean pose; `frequency_hz`:
    the dominant frequency of the motion (the peak of the angles' summed power spectrum, Hann-windowed after removing
    each angle's linear trend, refined by a parabola through the peak bin and its neighbours; None below 1e-6°, where
    there is no motion to have a frequency). Uniformly sampled times are assumed.
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(angles_deg, dtype=float).reshape(len(t), -1)
    inside = t >= from_s - 1e-9
    t, a = t[inside], a[inside]
    if len(t) < 4:
        return {
            "from_s": from_s,
            "samples": len(t),
            "peak_to_peak_deg": None,
            "rms_deg": None,
            "frequency_hz": None,
        }
    dev = a - a.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum(dev**2, axis=1))))
    frequency = None
    if rms > 1e-6:
        dt = float(np.median(np.diff(t)))
        trend = np.polynomial.polynomial.polyfit(t - t[0], dev, 1)
        detrended = dev - np.polynomial.polynomial.polyval(t - t[0], trend).T
        power = np.sum(np.abs(np.fft.rfft(detrended * np.hanning(len(t))[:, None], axis=0)) ** 2, axis=1)
        k = int(np.argmax(power[1:])) + 1
        shift = 0.0
        if 2 <= k < len(power) - 1:  # not through the DC bin, whose power the trend's residue can hold
            lo, mid, hi = power[k - 1], power[k], power[k + 1]
            denom = lo - 2.0 * mid + hi
            shift = float(np.clip(0.5 * (lo - hi) / denom, -0.5, 0.5)) if denom < 0 else 0.0
        frequency = float((k + shift) / (len(t) * dt))
    return {
        "from_s": from_s,
        "samples": len(t),
        "peak_to_peak_deg": float(np.max(np.ptp(a, axis=0))),
        "rms_deg": rms,
        "frequency_hz": frequency,
    }


def push_scenario(cfg: ToneBenchConfig, tone: float | None, duration_s: float | None = None) -> Scenario:
    """A still target straight ahead at eye height; tone None: a scenario without tone keys (today's). Its length:
    the push's run, or `duration_s`."""
    target = EYE_MIDPOINT_NEUTRAL_M + np.array([TARGET_DISTANCE_M, 0.0, 0.0])
    obj: dict[str, Any] = {
        "name": "push",
        "duration_s": cfg.hold_s + cfg.push_s + cfg.after_s if duration_s is None else duration_s,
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
    tail = sway(tick_t, rollout.head_world_deg, scenario.duration_s - min(TAIL_SWAY_S, 0.5 * cfg.after_s))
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
        "tail_sway_deg": tail["peak_to_peak_deg"],
        "tail_sway_hz": tail["frequency_hz"],
        "collapsed": rollout.collapsed,
        "collapse_reason": rollout.collapse_reason,
        "realtime_factor": float(rollout.sim_s / wall) if wall > 0 else None,
        "_series": (t, defl, rollout.activations),
    }


def hold_once(model: NeckModel, controller: VoluntaryController, cfg: ToneBenchConfig, tone: float) -> dict[str, Any]:
    """A hold without a push for `sway_hold_s` at `tone`: the head's sway from `sway_from_s` on (`sway`), its mean
    angle error there, and the effort; plus the raw per-tick series (for the plot)."""
    from neckhead.control.evaluate import loop_settings_for

    scenario = push_scenario(cfg, tone, cfg.sway_hold_s)
    loop = ClosedLoop(model, controller, loop_settings_for(controller, cfg.loop, scenario))
    rollout = loop.run(scenario)
    window = rollout.t_s >= cfg.sway_from_s - 1e-9
    measured = sway(rollout.t_s, rollout.head_world_deg, cfg.sway_from_s)
    return {
        "tone": tone,
        "hold_sway_deg": measured["peak_to_peak_deg"],
        "hold_sway_rms_deg": measured["rms_deg"],
        "hold_sway_hz": measured["frequency_hz"],
        "window_s": [cfg.sway_from_s, cfg.sway_hold_s],
        "mean_error_deg": float(rollout.head_error_deg[window].mean()) if window.any() else None,
        "mean_activation": float(rollout.activations[window].mean()) if window.any() else None,
        "collapsed": rollout.collapsed,
        "_series": (rollout.t_s, rollout.head_world_deg),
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


def acceptance(rows: list[dict[str, Any]], holds: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The issue's checks on this run's push rows and hold rows (pure); `not measured` when the rows a check needs are
    missing."""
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
    still = [
        {
            "controller": r["controller"],
            "tone": r["tone"],
            "what": what,
            "sway_deg": r[key],
            "pass": r[key] is not None and r[key] <= HOLD_SWAY_MAX_DEG,
        }
        for what, key, source in (("hold", "hold_sway_deg", holds or []), ("after push", "tail_sway_deg", toned))
        for r in source
    ]
    checks["holds_still"] = check_all(
        still,
        target=f"peak-to-peak sway <= {HOLD_SWAY_MAX_DEG:g} deg",
        failing=[
            f"{r['controller']} tone {r['tone']:g} {r['what']}: {fmt(r['sway_deg'])}°" for r in still if not r["pass"]
        ],
    )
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


def hold_table_markdown(holds: list[dict[str, Any]]) -> str:
    """The holds without a push: sway (peak-to-peak, RMS, frequency), mean error and effort per controller and tone."""
    lines = [
        "| controller | tone | sway peak-to-peak (°) | sway RMS (°) | frequency (Hz) | mean error (°) | "
        "mean activation |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in holds:
        lines.append(
            f"| {r['controller']} | {r['tone']:g} | {fmt(r['hold_sway_deg'], 3)} | {fmt(r['hold_sway_rms_deg'], 3)} | "
            f"{fmt(r['hold_sway_hz'], 1)} | {fmt(r['mean_error_deg'], 3)} | {fmt(r['mean_activation'], 3)} |"
        )
    return "\n".join(lines)


def run_tone_bench(model: NeckModel, cfg: ToneBenchConfig, progress: Any = print) -> dict[str, Any]:
    """Every (controller, direction, tone) push, the tone-0 reproduction run, every (controller, tone) hold, the
    checks, the tables, the plot."""
    from neckhead.control.controllers import build_controller

    t_start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    holds: list[dict[str, Any]] = []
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
                    f"recover {fmt(row['recover_s'], 3)} s, effort {fmt(row['mean_activation_hold'], 3)}, "
                    f"sway after {fmt(row['tail_sway_deg'], 3)}°"
                )
        for tone in cfg.tones:
            hold = {"controller": label, **hold_once(model, controller, cfg, tone)}
            series[f"{label}|hold|{tone:g}"] = hold.pop("_series")
            holds.append(hold)
            progress(
                f"  {label:>10} {'hold':>8} tone {tone:<4g} sway {fmt(hold['hold_sway_deg'], 3)}° peak-to-peak, "
                f"{fmt(hold['hold_sway_rms_deg'], 3)}° RMS at {fmt(hold['hold_sway_hz'], 1)} Hz"
            )
    checks = acceptance(rows, holds)
    result: dict[str, Any] = {
        "bench": "tone",
        "model": model.name,
        "config": cfg.to_dict(),
        "tone_activation": TONE_ACTIVATION,
        "rows": rows,
        "table_markdown": table_markdown(rows),
        "holds": holds,
        "hold_table_markdown": hold_table_markdown(holds),
        "acceptance": checks,
        "wall_s": time.perf_counter() - t_start,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg": list(os.getloadavg())},
    }
    if cfg.plot is not None:
        from neckhead.bench.plots import plot_tone

        plot_tone(result, series, cfg.plot)
        result["plot"] = str(cfg.plot)
    return result
