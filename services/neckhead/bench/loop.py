"""`neckhead bench loop`: the closed loop's real-time factor and where a physics step's time goes (issue 15).

For each controller (the oracle, and every ONNX model given) on each scenario (default `level_doll_orbit` and
`wagon_ride`, whole), one `ClosedLoop` runs the scenario `repeats` times after a short warm-up; the real-time
factor (simulated over wall seconds) and the wall time per physics step are reported as median and spread over the
repeats, never the best run. Then one more run under cProfile splits a physics step: MuJoCo's own `mj_step1` and
`mj_step2` (C calls, timed accurately), the Python pieces of the step (base drive, reflex, eyes) and the
per-tick work (observation, controller, state), each in µs per physics step; cProfile adds its per-call overhead to
the Python pieces, so the split is for proportions, the repeats for the figures. The floor is MuJoCo alone: the
same model and state stepped with nothing else (the controls and base force the reset left), µs per step and the
real-time factor it would allow.
"""

from __future__ import annotations

import cProfile
import os
import platform
import pstats
import time
from collections.abc import Callable
from typing import Any

import mujoco

from neckhead.bench.report import check, spread, verdict
from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, VoluntaryController, World
from neckhead.simulation.scenario import load_scenario

SCENARIOS = ("level_doll_orbit", "wagon_ride")
TARGET_RTF = 5.0
WARMUP_S = 0.5
FLOOR_STEPS = 2000

# what the profile groups into, by (file suffix, function name) of cProfile's entries; "tot": own time, "cum": with
# callees. MuJoCo's C calls are listed by their names (cProfile reports builtins with "~" as the file).
_PIECES: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "mujoco mj_step1": ("tot", (("~", "mj_step1"),)),
    "mujoco mj_step2": ("tot", (("~", "mj_step2"),)),
    "base drive": ("cum", (("base_drive.py", "apply_planned"), ("base_drive.py", "apply"))),
    "stretch reflex": ("cum", (("reflex.py", "apply"), ("reflex.py", "control"))),
    "eyes (oculomotor + eye joints)": ("cum", (("gaze.py", "track"),)),
    "observation (IK, statics problem)": ("cum", (("loop.py", "observe"),)),
    "controller (oracle's solve, or ONNX)": ("cum", (("loop.py", "activations"), ("controllers.py", "activations"))),
    "tick state (face, frames)": ("cum", (("loop.py", "_state"),)),
}


def _matches(file: str, func: str, suffix: str, name: str) -> bool:
    """cProfile names a C builtin "<built-in method mujoco._functions.mj_step1>" in file "~"."""
    if suffix == "~":
        return file == "~" and func.endswith(f".{name}>")
    return func == name and file.endswith(suffix)


def _profile_pieces(stats: pstats.Stats, n_steps: int) -> dict[str, float]:
    """µs per physics step of each piece (an absent one, e.g. another version's function name, counts 0)."""
    raw: dict[tuple[str, int, str], tuple[int, int, float, float, Any]] = stats.stats  # type: ignore[attr-defined]
    out: dict[str, float] = {}
    for piece, (kind, keys) in _PIECES.items():
        total = 0.0
        for (file, _line, func), (_cc, _nc, tt, ct, _callers) in raw.items():
            if any(_matches(file, func, suffix, f) for suffix, f in keys):
                total += tt if kind == "tot" else ct
        out[piece] = total / n_steps * 1e6
    return out


def _floor_us_per_step(loop: ClosedLoop, scenario_name: str) -> float:
    """MuJoCo alone on the loop's model from its reset state: µs per mj_step1 + mj_step2."""
    loop.reset(World(load_scenario(scenario_name)))
    m, d = loop.mj, loop.data
    t0 = time.perf_counter()
    for _ in range(FLOOR_STEPS):
        mujoco.mj_step1(m, d)
        mujoco.mj_step2(m, d)
    return (time.perf_counter() - t0) / FLOOR_STEPS * 1e6


def _measure(loop: ClosedLoop, scenario_name: str, repeats: int, seconds: float | None) -> dict[str, Any]:
    scenario = load_scenario(scenario_name)
    loop.run(scenario, until_s=WARMUP_S)
    rtf: list[float] = []
    us: list[float] = []
    collapsed = False
    for _ in range(repeats):
        r = loop.run(scenario, until_s=seconds)
        collapsed = collapsed or r.collapsed
        steps = r.sim_s / loop.settings.physics_dt_s
        rtf.append(r.sim_s / r.wall_s)
        us.append(r.wall_s / steps * 1e6)
    prof = cProfile.Profile()
    prof.enable()
    r = loop.run(scenario, until_s=seconds)
    prof.disable()
    n_steps = round(r.sim_s / loop.settings.physics_dt_s)
    stats = pstats.Stats(prof)
    pieces = _profile_pieces(stats, n_steps)
    profiled_total = float(stats.total_tt) / n_steps * 1e6  # type: ignore[attr-defined]
    pieces["everything else"] = max(0.0, profiled_total - sum(pieces.values()))
    return {
        "scenario": scenario_name,
        "sim_s": r.sim_s,
        "collapsed": collapsed,
        "rtf": spread(rtf),
        "us_per_step": spread(us),
        "profile_us_per_step": {k: round(v, 1) for k, v in pieces.items()},
        "profiled_us_per_step": round(profiled_total, 1),
    }


def run_loop_bench(
    model: NeckModel,
    controllers: list[tuple[str, Callable[[], tuple[VoluntaryController, LoopSettings]]]],
    *,
    scenarios: tuple[str, ...] = SCENARIOS,
    repeats: int = 5,
    seconds: float | None = None,
) -> dict[str, Any]:
    """Every controller (label, factory of the controller and its loop settings) on every scenario."""
    load_start = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    floor: dict[str, float] = {}
    for label, make in controllers:
        controller, settings = make()
        loop = ClosedLoop(model, controller, settings)
        for name in scenarios:
            row = {"controller": label, **_measure(loop, name, repeats, seconds)}
            rows.append(row)
            print(
                f"{label:>12} {name:<18} RTF {row['rtf']['median']:.2f} ({row['rtf']['min']:.2f}-"
                f"{row['rtf']['max']:.2f}), {row['us_per_step']['median']:.0f} us/step",
                flush=True,
            )
        if not floor:
            us = [_floor_us_per_step(loop, scenarios[0]) for _ in range(repeats)]
            s = spread(us)
            floor = {"us_per_step_median": s["median"], "us_per_step_min": s["min"], "us_per_step_max": s["max"]}
            floor["rtf_ceiling"] = 1e6 * settings.physics_dt_s / s["median"]
    ok = all(r["rtf"]["median"] >= TARGET_RTF and not r["collapsed"] for r in rows) if rows else None
    checks: dict[str, Any] = {
        "rtf_at_least_5": check(ok, rtf_median={f"{r['controller']}/{r['scenario']}": r["rtf"]["median"] for r in rows})
    }
    checks["verdict"] = verdict(checks.values())
    return {
        "bench": "loop",
        "repeats": repeats,
        "seconds": seconds,
        "rows": rows,
        "mujoco_floor": floor,
        "acceptance": checks,
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "processor": platform.processor(),
            "load_avg_start": load_start,
            "load_avg_end": [round(x, 2) for x in os.getloadavg()],
        },
        "wall_s": time.perf_counter() - t0,
    }


def oracle_factory() -> tuple[VoluntaryController, LoopSettings]:
    return OracleController(), LoopSettings()


def onnx_factory(ref: str, model: NeckModel) -> Callable[[], tuple[VoluntaryController, LoopSettings]]:
    """An in-process ONNX controller (one thread) with the setpoint its architecture expects."""

    def make() -> tuple[VoluntaryController, LoopSettings]:
        from neckhead.control.controllers import onnx_controller

        ctrl = onnx_controller(ref, model)
        return ctrl, LoopSettings(setpoint=ctrl.preferred_setpoint)

    return make


def median_table(result: dict[str, Any]) -> str:
    """Markdown: RTF median (spread) and µs per step per row, then the profile split."""
    lines = [
        "| controller | scenario | RTF median (min–max) | µs / step |",
        "|---|---|---|---|",
    ]
    for r in result["rows"]:
        rtf, us = r["rtf"], r["us_per_step"]
        lines.append(
            f"| {r['controller']} | {r['scenario']} | {rtf['median']:.2f} ({rtf['min']:.2f}–{rtf['max']:.2f}) | "
            f"{us['median']:.0f} |"
        )
    pieces = list(result["rows"][0]["profile_us_per_step"]) if result["rows"] else []
    lines += [
        "",
        "| piece (µs per physics step, under cProfile) | "
        + " | ".join(f"{r['controller']}/{r['scenario']}" for r in result["rows"])
        + " |",
    ]
    lines.append("|---|" + "---|" * len(result["rows"]))
    for p in pieces:
        lines.append(f"| {p} | " + " | ".join(f"{r['profile_us_per_step'][p]:.0f}" for r in result["rows"]) + " |")
    floor = result.get("mujoco_floor") or {}
    if floor:
        lines += [
            "",
            f"MuJoCo alone: {floor['us_per_step_median']:.0f} µs/step (RTF ceiling {floor['rtf_ceiling']:.2f})",
        ]
    return "\n".join(lines)
