"""`neckhead bench eyes`: the oculomotor model against the literature, and gaze error in the closed loop.

Measured (docs/closed-loop.md "Eyes"):
* the main sequence: saccades of 2–40° made by the oculomotor model alone (head still): duration (eye speed above
  5°/s) and peak velocity against Carpenter's D = 2.2 ms/deg · A + 21 ms and Vp = 500°/s · (1 − exp(−A / 7°));
* pursuit gain and lag on sinusoids of 10, 20 and 40°/s peak speed (the model alone), against what the settings
  imply, and on the library's `pursuit_10/20/40` ramps in the closed loop with the oracle (gaze = eye in space);
* gaze error (every tick, and outside gaze shifts) with the oracle on `pursuit_*` and `gaze_steps_40`, the time
  each 40° step takes to bring gaze within 2° of the target;
* the head's share of gaze shifts of 5–40° from straight ahead (one short run per amplitude built here, the
  experiments' protocol: head and eyes aligned first), with head-eye coordination off ("align", the default) and
  on ("coordinate").
No trained network is needed: the oracle is the controller. The checks are this bench's own targets (below).
"""

from __future__ import annotations

import itertools
import math
import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.report import check, check_all, verdict
from neckhead.biomech.frames import direction_angles, directions
from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, World
from neckhead.simulation.oculomotor import (
    Oculomotor,
    OculomotorSettings,
    main_sequence_duration_s,
    main_sequence_peak_deg_s,
)
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, Scenario, load_scenario

AMPLITUDES_DEG = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0)
PURSUIT_SPEEDS_DEG_S = (10, 20, 40)
SWEEP_DEG = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0)
MOVING_DEG_S = 5.0
"""Eye speed above which a saccade counts as moving (its measured duration)."""
TARGETS: dict[str, Any] = {
    "main_sequence_rel": 0.10,
    "pursuit_gain_abs": 0.05,
    "pursuit_lag_s": 0.015,
    "loop_pursuit_gain_abs": 0.1,
    "pursuit_gaze_rms_deg": {10: 1.5, 20: 2.0, 40: 4.0},
    "step_gaze_within_2_deg_s": 0.5,
    "coordinated_head_share_small_deg": 1.0,
    "coordinated_head_share_tolerance_deg": 3.0,
}
"""This bench's targets: the main sequence within 10 % (the issue's), pursuit gain/lag within 0.05 / 15 ms of what
the settings imply (model alone) and within 0.1 of the gain in the loop, gaze RMS on the pursuit ramps, gaze on
target within 0.5 s of a 40° step (latency 0.2 s + flight 0.11 s + a corrective saccade), and with coordination the
head still (< 1°) for shifts within the eyes' comfortable range and within 3° of what lies beyond it for larger ones,
growing with the amplitude."""


# ---- the oculomotor model alone --------------------------------------------------------------------------------
def main_sequence(settings: OculomotorSettings, dt_s: float = 0.001) -> list[dict[str, Any]]:
    """One saccade per amplitude, head still: measured duration and peak velocity against the literature curves."""
    rows = []
    for amp in AMPLITUDES_DEG:
        eye = Oculomotor(settings, dt_s, (-math.pi / 3, math.pi / 3), (-math.pi / 3, math.pi / 3))
        yaw = []
        for k in range(round(0.6 / dt_s)):
            eye.step((math.radians(amp) if k * dt_s >= 0.05 else 0.0, 0.0), (0.0, 0.0, 0.0))
            yaw.append(math.degrees(eye.yaw))
        speed = np.diff(np.array(yaw)) / dt_s
        moving = np.flatnonzero(speed > MOVING_DEG_S)
        duration = float((moving[-1] - moving[0] + 1) * dt_s)
        peak = float(speed.max())
        d_ref, v_ref = float(main_sequence_duration_s(amp, settings)), float(main_sequence_peak_deg_s(amp, settings))
        rows.append(
            {
                "amplitude_deg": amp,
                "duration_s": duration,
                "peak_deg_s": peak,
                "literature_duration_s": d_ref,
                "literature_peak_deg_s": v_ref,
                "duration_rel_error": duration / d_ref - 1.0,
                "peak_rel_error": peak / v_ref - 1.0,
                "landing_error_deg": yaw[-1] - amp,
            }
        )
    return rows


def fit_gain_lag(
    t_s: np.ndarray, response: np.ndarray, stimulus: np.ndarray, keep: np.ndarray, max_lag_s: float = 0.3
) -> tuple[float, float]:
    """Gain g and lag L of response(t) ≈ g · stimulus(t − L) over the kept samples (least squares, L on a 1 ms
    grid): pursuit's gain and lag whatever the waveform."""
    best = (math.inf, 0.0, 0.0)
    for lag in np.arange(0.0, max_lag_s + 1e-9, 0.001):
        shifted = np.interp(t_s - lag, t_s, stimulus)
        x, y = shifted[keep], response[keep]
        denom = float(x @ x)
        if denom <= 0:
            continue
        g = float(x @ y) / denom
        resid = float(np.sum((y - g * x) ** 2))
        if resid < best[0]:
            best = (resid, g, float(lag))
    return best[1], best[2]


def _flight_mask(t_s: np.ndarray, eye: Oculomotor, pad_s: float) -> np.ndarray:
    flying = np.zeros(t_s.shape, dtype=bool)
    for s in eye.saccades:
        flying |= (t_s >= s.t_launch_s - pad_s) & (t_s <= s.t_launch_s + s.duration_s + pad_s)
    return flying


def pursuit_sinusoid(
    settings: OculomotorSettings,
    peak_deg_s: float,
    amp_deg: float = 20.0,
    dt_s: float = 0.001,
    duration_s: float = 12.0,
) -> dict[str, Any]:
    """The model alone pursuing amp·sin(ωt) (head still): gain and lag of the eye's velocity, saccades cut out."""
    amp = math.radians(amp_deg)
    w = math.radians(peak_deg_s) / amp
    eye = Oculomotor(settings, dt_s, (-math.pi / 3, math.pi / 3), (-math.pi / 3, math.pi / 3))
    n = round(duration_s / dt_s)
    t = np.arange(n) * dt_s
    yaw = np.empty(n)
    for k in range(n):
        eye.step((amp * math.sin(w * t[k]), 0.0), (0.0, 0.0, 0.0))
        yaw[k] = eye.yaw
    keep = ~_flight_mask(t, eye, 2 * dt_s) & (t > 2.0)
    gain, lag = fit_gain_lag(t, np.gradient(yaw, dt_s), amp * w * np.cos(w * t), keep)
    tau = settings.pursuit_time_constant_s
    return {
        "peak_deg_s": peak_deg_s,
        "frequency_hz": w / (2 * math.pi),
        "gain": gain,
        "lag_s": lag,
        "expected_gain_linear": settings.pursuit_gain / math.sqrt(1 + (w * tau) ** 2),
        "expected_lag_s": settings.pursuit_latency_s + math.atan(w * tau) / w,
        "linear_range": peak_deg_s <= settings.pursuit_linear_deg_s,
        "saccades": len(eye.saccades),
    }


# ---- the closed loop -------------------------------------------------------------------------------------------
def gaze_shift_scenario(amplitude_deg: float) -> Scenario:
    """The experiments' protocol: head and eyes on a target straight ahead, 1 m away, that jumps amplitude_deg to the
    left at 0.5 s (keys 1 ms apart) and stays 1.5 s."""
    yaw = np.array([0.0, 0.0, amplitude_deg, amplitude_deg])
    p = EYE_MIDPOINT_NEUTRAL_M + directions(np.radians(yaw), np.zeros(4))
    return Scenario(
        name=f"gaze_shift_{amplitude_deg:g}",
        duration_s=2.0,
        target_keys=np.round(np.column_stack([[0.0, 0.5, 0.501, 2.0], p]), 5),
        shoulder_keys=np.array([[0.0, 0.0, 0.0]]),
        description=f"bench eyes: a {amplitude_deg:g}° gaze shift from straight ahead, 1 m from the eyes.",
        tags=("level",),
    )


def _trace(model: NeckModel, scenario: Scenario, settings: LoopSettings) -> tuple[dict[str, np.ndarray], ClosedLoop]:
    """Run with the oracle, recording per tick: gaze error, the gaze-shift flag, head, gaze and target yaw."""
    loop = ClosedLoop(model, OracleController(), settings)
    first = loop.reset(World(scenario))
    names = ("t_s", "gaze_error_deg", "shift", "head_yaw_deg", "gaze_yaw_deg", "target_yaw_deg", "head_error_deg")
    rec: dict[str, list[float]] = {k: [] for k in names}

    def record(state: Any) -> None:
        d = loop.data
        axes = [d.xmat[e.body_id].reshape(3, 3)[:, 0] for e in loop.eyes.eyes]
        gaze = np.mean(axes, axis=0) if axes else loop.eyes.head_frame(d)[:, 0]
        rec["t_s"].append(state.t_s)
        rec["gaze_error_deg"].append(state.gaze_error_deg)
        rec["shift"].append(float(state.saccade))
        rec["head_yaw_deg"].append(state.head_yaw_world_deg)
        rec["gaze_yaw_deg"].append(math.degrees(direction_angles(gaze)[0]))
        rec["target_yaw_deg"].append(math.degrees(direction_angles(state.target_m - loop.eyes.eye_point(d))[0]))
        rec["head_error_deg"].append(state.head_error_deg)

    record(first)
    for _ in range(round(scenario.duration_s * settings.control_hz)):
        state = loop.tick()
        if state.collapsed:
            break
        record(state)
    return {k: np.array(v) for k, v in rec.items()}, loop


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"rms": None, "p95": None, "max": None}
    return {"rms": float(np.sqrt(np.mean(x**2))), "p95": float(np.percentile(x, 95)), "max": float(x.max())}


def loop_run(model: NeckModel, scenario: Scenario, settings: LoopSettings) -> tuple[dict[str, Any], dict[str, Any]]:
    """Gaze error, pursuit gain/lag in space and the steps' gaze times of one oracle run; and its trace."""
    tr, loop = _trace(model, scenario, settings)
    t = tr["t_s"]
    dt = 1.0 / settings.control_hz
    flying = np.zeros(t.shape, dtype=bool)
    for s in loop.eyes.saccades:
        flying |= (t >= s.t_launch_s - dt) & (t <= s.t_launch_s + s.duration_s + 2 * dt)
    shift = tr["shift"] > 0
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "head_eye": settings.head_eye,
        "gaze_error_deg": _stats(tr["gaze_error_deg"]),
        "gaze_error_outside_shifts_deg": _stats(tr["gaze_error_deg"][~shift]),
        "head_error_deg": _stats(tr["head_error_deg"]),
        "gaze_shift_fraction": float(shift.mean()),
        "saccades": len(loop.eyes.saccades),
        "gyro": loop.eyes.gyro_source,
    }
    if "pursuit" in scenario.tags:
        gv, tv = (
            np.gradient(np.unwrap(np.radians(tr["gaze_yaw_deg"])), dt),
            np.gradient(np.unwrap(np.radians(tr["target_yaw_deg"])), dt),
        )
        gain, lag = fit_gain_lag(t, gv, tv, ~flying & (t > 1.0))
        out["pursuit"] = {"gain": gain, "lag_s": lag, "catch_up_saccades": len(loop.eyes.saccades)}
    steps = scenario.gaze_steps_s()
    if steps:
        times = []
        for s0 in steps:
            after = np.flatnonzero((t > s0 + 0.05) & (tr["gaze_error_deg"] < 2.0))
            times.append(float(t[after[0]] - s0) if after.size else None)
        out["steps"] = {"times_s": list(steps), "gaze_within_2_deg_s": times}
    return out, tr


def gaze_shifts(model: NeckModel, settings: LoopSettings) -> list[dict[str, Any]]:
    """One run per amplitude (SWEEP_DEG), starting aligned: the head's and the eyes' parts of the shift 1.5 s after
    the jump, the time gaze takes to come within 2° of the target, and the saccades made."""
    rows = []
    for amp in SWEEP_DEG:
        scenario = gaze_shift_scenario(amp)
        tr, loop = _trace(model, scenario, settings)
        t = tr["t_s"]
        before, end = int(np.searchsorted(t, 0.5)) - 1, len(t) - 1
        head = float(tr["head_yaw_deg"][end] - tr["head_yaw_deg"][before])
        seen = float(tr["target_yaw_deg"][end] - tr["target_yaw_deg"][before])
        within = np.flatnonzero((t > 0.55) & (tr["gaze_error_deg"] < 2.0))
        rows.append(
            {
                "amplitude_deg": amp,
                "head_deg": head,
                "eye_deg": amp - head,
                "seen_from_the_moving_eyes_deg": seen,
                "gaze_within_2_deg_s": float(t[within[0]] - 0.5) if within.size else None,
                "saccades_deg": [sac.amplitude_deg for sac in loop.eyes.saccades],
                "gaze_error_end_deg": float(tr["gaze_error_deg"][end]),
            }
        )
    return rows


# ---- the whole bench ------------------------------------------------------------------------------------------
def run_eyes_bench(out: Path, model: NeckModel, settings: LoopSettings | None = None) -> dict[str, Any]:
    settings = settings or LoopSettings()
    eye = settings.oculomotor()
    t0 = time.perf_counter()
    ms = main_sequence(eye, settings.physics_dt_s)
    sinusoids = [pursuit_sinusoid(eye, v, dt_s=settings.physics_dt_s) for v in PURSUIT_SPEEDS_DEG_S]
    runs, traces = [], {}
    for name in (*(f"pursuit_{v}" for v in PURSUIT_SPEEDS_DEG_S), "gaze_steps_40"):
        metrics, tr = loop_run(model, load_scenario(name), settings)
        runs.append(metrics)
        traces[name] = tr
        print(f"{name}: gaze RMS {metrics['gaze_error_deg']['rms']:.2f} deg", flush=True)
    shares = {}
    for mode in ("align", "coordinate"):
        shares[mode] = gaze_shifts(model, replace(settings, head_eye=mode))
        heads = ", ".join(f"{r['amplitude_deg']:g}: {r['head_deg']:.1f}" for r in shares[mode])
        print(f"gaze shifts ({mode}), head's part (deg): {heads}", flush=True)
    report: dict[str, Any] = {
        "bench": "eyes",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "load_avg": os.getloadavg()},
        "loop": settings.to_dict(),
        "oculomotor": eye.to_dict(),
        "model": {"name": model.name, "anatomy_hash": model.anatomy_hash},
        "main_sequence": ms,
        "pursuit_sinusoids": sinusoids,
        "loop_runs": runs,
        "head_share": shares,
        "eye_comfort_deg": settings.eye_comfort_deg,
        "targets": {k: v for k, v in TARGETS.items()},
        "wall_s": time.perf_counter() - t0,
    }
    report["acceptance"] = acceptance(report)
    plot = out.with_suffix(".png")
    plot_eyes(report, traces, plot)
    report["plot"] = str(plot)
    return report


def acceptance(report: dict[str, Any]) -> dict[str, Any]:
    """The bench's checks (pure: report in, checks out); a check with nothing to judge is `not measured`."""
    tg = TARGETS
    checks: dict[str, Any] = {}
    ms = [r for r in report.get("main_sequence", []) if 5.0 <= r["amplitude_deg"] <= 40.0]
    rel = tg["main_sequence_rel"]
    checks["main_sequence_within_10_percent"] = check_all(
        [
            {
                "amplitude_deg": r["amplitude_deg"],
                "duration_rel_error": r["duration_rel_error"],
                "peak_rel_error": r["peak_rel_error"],
                "pass": abs(r["duration_rel_error"]) <= rel and abs(r["peak_rel_error"]) <= rel,
            }
            for r in ms
        ],
        rows=len(ms),
        worst_duration=max((abs(r["duration_rel_error"]) for r in ms), default=None),
        worst_peak=max((abs(r["peak_rel_error"]) for r in ms), default=None),
    )
    lin = [p for p in report.get("pursuit_sinusoids", []) if p["linear_range"]]
    checks["pursuit_gain_and_lag_match_the_settings"] = check_all(
        [
            {
                "peak_deg_s": p["peak_deg_s"],
                "gain": p["gain"],
                "expected_gain": p["expected_gain_linear"],
                "lag_s": p["lag_s"],
                "expected_lag_s": p["expected_lag_s"],
                "pass": abs(p["gain"] - p["expected_gain_linear"]) <= tg["pursuit_gain_abs"]
                and abs(p["lag_s"] - p["expected_lag_s"]) <= tg["pursuit_lag_s"],
            }
            for p in lin
        ]
    )
    gain_setting = report.get("loop", {}).get("pursuit_gain", 0.9)
    linear_speed = report.get("loop", {}).get("pursuit_linear_deg_s", 30.0)
    runs = {(r["scenario"], r["head_eye"]): r for r in report.get("loop_runs", [])}
    loop_pursuit = []
    rms_rows = []
    for v, limit in tg["pursuit_gaze_rms_deg"].items():
        r = runs.get((f"pursuit_{v}", "align"))
        if r is None:
            continue
        rms = r["gaze_error_deg"]["rms"]
        rms_rows.append(
            {
                "scenario": r["scenario"],
                "gaze_rms_deg": rms,
                "limit_deg": limit,
                "pass": rms is not None and rms <= limit,
            }
        )
        if v <= linear_speed and "pursuit" in r:
            g = r["pursuit"]["gain"]
            loop_pursuit.append(
                {
                    "scenario": r["scenario"],
                    "gain": g,
                    "setting": gain_setting,
                    "pass": abs(g - gain_setting) <= tg["loop_pursuit_gain_abs"],
                }
            )
    checks["loop_pursuit_gain_near_the_setting"] = check_all(loop_pursuit, rows=loop_pursuit)
    checks["pursuit_gaze_rms"] = check_all(rms_rows, rows=rms_rows)
    fast = runs.get(("pursuit_40", "align"))
    slow = runs.get(("pursuit_20", "align"))
    saturates = None
    if fast is not None and slow is not None and "pursuit" in fast and "pursuit" in slow:
        saturates = fast["pursuit"]["gain"] < slow["pursuit"]["gain"] and fast["saccades"] > slow["saccades"]
    checks["pursuit_saturates_at_40_with_catch_up_saccades"] = check(
        saturates,
        gain_40=fast["pursuit"]["gain"] if fast and "pursuit" in fast else None,
        gain_20=slow["pursuit"]["gain"] if slow and "pursuit" in slow else None,
    )
    step = runs.get(("gaze_steps_40", "align"))
    times = step["steps"]["gaze_within_2_deg_s"] if step and "steps" in step else []
    checks["gaze_on_target_within_0_5_s_of_a_40_deg_step"] = check(
        all(x is not None and x <= tg["step_gaze_within_2_deg_s"] for x in times) if times else None,
        times_s=times,
        max_s=None if not times or None in times else max(times),
    )
    coord = report.get("head_share", {}).get("coordinate", [])
    comfort = report.get("eye_comfort_deg", 20.0)
    small = [r for r in coord if abs(r["amplitude_deg"]) < comfort - 1.0]
    large = sorted((r for r in coord if abs(r["amplitude_deg"]) > comfort + 1.0), key=lambda r: abs(r["amplitude_deg"]))
    grows = all(abs(b["head_deg"]) > abs(a["head_deg"]) for a, b in itertools.pairwise(large))
    beyond = all(
        abs(abs(r["head_deg"]) - (abs(r["amplitude_deg"]) - comfort)) <= tg["coordinated_head_share_tolerance_deg"]
        for r in large
    )
    checks["coordinated_head_share_grows_with_amplitude"] = check(
        (all(abs(r["head_deg"]) <= tg["coordinated_head_share_small_deg"] for r in small) and grows and beyond)
        if small and large
        else None,
        small_head_deg=[r["head_deg"] for r in small],
        large_head_deg=[r["head_deg"] for r in large],
    )
    checks["verdict"] = verdict(checks.values())
    return checks


def plot_eyes(report: dict[str, Any], traces: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """Main sequence vs the literature; pursuit gain and lag vs speed; gaze error traces; the head's share."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    _plot_main_sequence(axes[0, 0], report)
    _plot_pursuit(axes[0, 1], report)
    _plot_gaze_error(axes[1, 0], traces)
    _plot_head_share(axes[1, 1], report)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _legend(ax: Any, twin: Any, loc: str) -> None:
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc=loc)


def _plot_main_sequence(ax: Any, report: dict[str, Any]) -> None:
    s = OculomotorSettings(**report["oculomotor"])
    ms = report["main_sequence"]
    amp = np.array([r["amplitude_deg"] for r in ms])
    a = np.linspace(0.5, 45, 200)
    duration = 1000 * np.asarray(main_sequence_duration_s(a, s))
    ax.plot(a, duration, color="tab:blue", lw=1, label="Carpenter 1988: 2.2 ms/deg A + 21 ms")
    ax.plot(amp, [1000 * r["duration_s"] for r in ms], "o", color="tab:blue", label="duration, model (> 5°/s)")
    ax.set_xlabel("saccade amplitude (deg)")
    ax.set_ylabel("duration (ms)", color="tab:blue")
    twin = ax.twinx()
    twin.plot(a, np.asarray(main_sequence_peak_deg_s(a, s)), color="tab:red", lw=1, label="500 (1 - exp(-A/7°)) °/s")
    twin.plot(amp, [r["peak_deg_s"] for r in ms], "s", color="tab:red", label="peak velocity, model")
    twin.set_ylabel("peak velocity (deg/s)", color="tab:red")
    ax.set_title("saccades: the main sequence, model vs literature")
    _legend(ax, twin, "lower right")


def _plot_pursuit(ax: Any, report: dict[str, Any]) -> None:
    sin = report["pursuit_sinusoids"]
    sp = [p["peak_deg_s"] for p in sin]
    loops = [r for r in report["loop_runs"] if "pursuit" in r]
    lsp = [int(r["scenario"].split("_")[1]) for r in loops]
    ax.plot(sp, [p["gain"] for p in sin], "o-", label="gain, model alone (sinusoid peak speed)")
    ax.plot(sp, [p["expected_gain_linear"] for p in sin], "k:", label="gain the settings imply (linear range)")
    ax.plot(lsp, [r["pursuit"]["gain"] for r in loops], "s-", label="gain, closed loop (ramps, gaze in space)")
    ax.set_ylim(0, 1.1)
    ax.set_xlabel("target speed (deg/s)")
    ax.set_ylabel("pursuit gain")
    twin = ax.twinx()
    twin.plot(sp, [1000 * p["lag_s"] for p in sin], "o--", color="tab:green", label="lag, model alone")
    twin.plot(lsp, [1000 * r["pursuit"]["lag_s"] for r in loops], "s--", color="tab:olive", label="lag, closed loop")
    twin.set_ylabel("lag (ms)")
    twin.set_ylim(0, 250)
    ax.set_title("smooth pursuit")
    _legend(ax, twin, "lower left")


def _plot_gaze_error(ax: Any, traces: dict[str, dict[str, np.ndarray]]) -> None:
    for name, color in (("pursuit_40", "tab:purple"), ("pursuit_10", "tab:cyan"), ("gaze_steps_40", "tab:orange")):
        if name in traces:
            tr = traces[name]
            ax.plot(tr["t_s"], np.maximum(tr["gaze_error_deg"], 1e-3), lw=0.7, color=color, label=name)
    ax.set_yscale("log")
    ax.set_ylim(0.01, 60)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gaze error (deg, log)")
    ax.set_title("gaze error with the oracle controller")
    ax.legend(fontsize=8)


def _plot_head_share(ax: Any, report: dict[str, Any]) -> None:
    comfort = report["eye_comfort_deg"]
    for mode, marker in (("align", "o"), ("coordinate", "s")):
        rows = report["head_share"].get(mode, [])
        amps = [abs(r["amplitude_deg"]) for r in rows]
        ax.plot(amps, [abs(r["head_deg"]) for r in rows], marker, label=f"head, {mode}")
    aa = np.linspace(0, 42, 50)
    ax.plot(aa, aa, "k:", lw=0.8, label="all of it")
    ax.plot(aa, np.maximum(0, aa - comfort), "k--", lw=0.8, label=f"what lies beyond the eyes' {comfort:g}°")
    ax.set_xlabel("gaze shift amplitude (deg)")
    ax.set_ylabel("head's part after 1.5 s (deg)")
    ax.set_title("head-eye coordination")
    ax.legend(fontsize=8)
