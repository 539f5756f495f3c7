"""`neckhead bench sim`: every library scenario with every controller, in the closed loop (paper §4.2 and beyond).

Controllers: the oracle (static optimum of the desired pose each tick: the floor), the reflex alone, the paper's
SdA as trained from static pairs, the SdA after closed-loop aggregation, the proprioceptive `state` variant, and
the 2006 shallow baseline with a level-shoulder reflex setpoint (what that system assumed). Optionally the
aggregated SdA again at a 2 ms physics step (the speed/accuracy trade). Runs go to worker processes (one core
each); the JSON holds one row per (controller, scenario), a table, the acceptance checks of the issue, and plots.
"""

from __future__ import annotations

import math
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.eyes import PURSUIT_SPEEDS_DEG_S
from neckhead.bench.eyes import TARGETS as EYE_TARGETS
from neckhead.bench.report import check, check_all, fmt, verdict
from neckhead.simulation.loop import LoopSettings
from neckhead.simulation.scenario import Scenario, library_scenarios, load_scenario, scale_scenario

_MODEL: Any = None
_SCENARIO_FACTOR = 1.0

ModelArgs = tuple[Path | None, str | None, str | None]
"""(--mjcf, --head-body, --base-body); (None, None, None): the built-in neck72."""


def _init_worker(model_args: ModelArgs = (None, None, None)) -> None:
    global _MODEL, _SCENARIO_FACTOR
    import onnxruntime  # noqa: F401  (load once per worker)

    from neckhead.biomech.model import load_model
    from neckhead.biomech.registry import model_range

    _MODEL = load_model(*model_args)
    _SCENARIO_FACTOR = model_range(_MODEL).scenario_factor


def fitted_scenario(scenario: Scenario, model: Any, factor: float) -> Scenario:
    """The scenario in the model's range: scaled about its eyes by its declared factor (as is for neck72)."""
    return scenario if factor == 1.0 else scale_scenario(scenario, factor, model.eye_midpoint_neutral_m)


def _run_one(job: tuple[str, str, str, dict[str, Any]]) -> dict[str, Any]:
    label, spec, scenario_ref, loop_kw = job
    from neckhead.control.controllers import build_controller
    from neckhead.control.evaluate import evaluate, loop_settings_for

    scenario = fitted_scenario(load_scenario(scenario_ref), _MODEL, _SCENARIO_FACTOR)
    controller = build_controller(spec, _MODEL)
    settings = loop_settings_for(controller, LoopSettings(**loop_kw), scenario)
    if "physics_dt_s" in loop_kw:
        settings = replace(settings, physics_dt_s=loop_kw["physics_dt_s"])
    metrics, rollout = evaluate(_MODEL, controller, scenario, settings)
    metrics["label"] = label
    metrics["model_dir"] = spec if spec not in ("oracle", "reflex") else None
    metrics["base_tracking"] = {
        "max_error_mm": float(np.max(rollout.base_error[:, 0])) * 1e3 if len(rollout.base_error) else None,
        "max_error_deg": float(np.max(rollout.base_error[:, 1])) if len(rollout.base_error) else None,
    }
    metrics["series"] = {
        "t_s": rollout.t_s[::5].round(3).tolist(),
        "head_error_deg": np.nan_to_num(rollout.head_error_deg[::5]).round(3).tolist(),
    }
    return metrics


def controller_specs(sda: Path | None, state: Path | None, shallow: Path | None) -> list[tuple[str, str]]:
    """(label, spec) of every controller the bench compares, in table order. A run directory's `aggregated/` model
    is used when it exists, and then the label says so."""
    specs: list[tuple[str, str]] = [("oracle", "oracle"), ("reflex_only", "reflex")]
    if sda is not None:
        specs.append(("sda_static", str(sda)))
        if (sda / "aggregated" / "model.onnx").is_file():
            specs.append(("sda_aggregated", str(sda / "aggregated")))
    if state is not None:
        if (state / "aggregated" / "model.onnx").is_file():
            specs.append(("state (aggregated)", str(state / "aggregated")))
        else:
            specs.append(("state", str(state)))
    if shallow is not None:
        specs.append(("shallow_level_setpoint", str(shallow)))
    return specs


def _row(m: dict[str, Any]) -> dict[str, Any]:
    he, ge, hold = m["head_error_deg"], m["gaze_error_deg"], m["hold_head_error_deg"]
    return {
        "controller": m["label"],
        "model_dir": m.get("model_dir"),
        "scenario": m["scenario"],
        "head_rms_deg": he["rms"],
        "head_p95_deg": he["p95"],
        "head_max_deg": he["max"],
        "hold_rms_deg": hold["rms"],
        "gaze_rms_deg": ge["rms"],
        "gaze_all_rms_deg": m.get("gaze_error_all_ticks_deg", {}).get("rms"),
        "max_settle_s": m["steps"]["max_settle_s"],
        "steps": m["steps"]["count"],
        "all_settled": m["steps"]["all_settled"],
        "collapsed": m["collapsed"],
        "collapse_time_s": m["collapse_time_s"],
        "realtime_factor": m["realtime_factor"],
        "physics_dt_s": m["loop"]["physics_dt_s"],
        "setpoint": m["loop"]["setpoint"],
        "face": m["face"],
        "base_error_max_mm": m.get("base_tracking", {}).get("max_error_mm"),
        "base_error_max_deg": m.get("base_tracking", {}).get("max_error_deg"),
    }


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| controller | scenario | head RMS° | p95° | max° | hold RMS° | gaze RMS° fixating / all | max settle s "
        "| collapsed | RTF "
        "| base err mm / ° |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        coll = f"at {r['collapse_time_s']:.1f} s" if r["collapsed"] else "no"
        base = r.get("base_error_max_mm"), r.get("base_error_max_deg")
        lines.append(
            f"| {r['controller']} | {r['scenario']} | {fmt(r['head_rms_deg'])} | {fmt(r['head_p95_deg'])} | "
            f"{fmt(r['head_max_deg'])} | {fmt(r['hold_rms_deg'])} | "
            f"{fmt(r['gaze_rms_deg'])} / {fmt(r.get('gaze_all_rms_deg'))} | "
            f"{fmt(r['max_settle_s'])} | {coll} | {fmt(r['realtime_factor'], 1)} | "
            f"{'n/a' if base[0] is None else f'{base[0]:.1e}'} / {'n/a' if base[1] is None else f'{base[1]:.1e}'} |"
        )
    return "\n".join(lines)


def matrix(rows: list[dict[str, Any]]) -> str:
    """Issue 15's table: one line per scenario, one column per controller (head error RMS / p95 / max in degrees,
    "collapsed at T s" after a collapse), and a last column naming the controllers that collapsed there."""
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["controller"], r["scenario"]): r for r in rows}
    lines = [
        "| scenario | " + " | ".join(controllers) + " | collapsed |",
        "|---|" + "---|" * len(controllers) + "---|",
    ]
    for s in scenarios:
        cells, fell = [], []
        for c in controllers:
            r = by.get((c, s))
            if r is None:
                cells.append("not run")
                continue
            cell = f"{fmt(r['head_rms_deg'])} / {fmt(r['head_p95_deg'])} / {fmt(r['head_max_deg'])}"
            if r["collapsed"]:
                fell.append(c)
                cell += f" (collapsed at {fmt(r['collapse_time_s'], 1)} s)"
            cells.append(cell)
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {', '.join(fell) or 'none'} |")
    return "\n".join(lines)


def acceptance(rows: list[dict[str, Any]], scenarios: list[Scenario], *, has_eyes: bool = True) -> dict[str, Any]:
    """The issue's acceptance checks on this run's rows (pure: rows in, checks out). Each check is pass, fail or
    `not measured` (none of the rows it needs ran: e.g. no aggregated SdA, no shallow baseline, only level
    scenarios); `verdict` is pass only when every check passed. A model without eyes (neck6d) has no gaze check:
    its "gaze" is the head's own error, already judged."""
    by = {(r["controller"], r["scenario"]): r for r in rows}
    tags = {s.name: set(s.tags) for s in scenarios}
    wide_scenarios = {s.name: bool(np.max(np.abs(s.shoulder_keys[:, 1:])) > 25.0 + 1e-9) for s in scenarios}
    deep = "sda_aggregated"
    checks: dict[str, Any] = {}
    deep_rows = [r for r in rows if r["controller"] == deep]
    checks["deep_never_collapses"] = check(
        not any(r["collapsed"] for r in deep_rows) if deep_rows else None,
        rows=len(deep_rows),
        collapsed_on=[r["scenario"] for r in deep_rows if r["collapsed"]],
    )
    ratio_checks = []
    for r in deep_rows:
        sc_tags = tags.get(r["scenario"], set())
        oracle = by.get(("oracle", r["scenario"]))
        if not ({"varying_shoulders", "fixed_tilt"} & sc_tags) or oracle is None:
            continue
        wide = wide_scenarios.get(r["scenario"], False)
        limit = math.inf if wide else 3.0 if "varying_shoulders" in sc_tags else 2.0
        ratio_limit = 1.2 if wide else 1.5  # issue 15 §3 on the ±35° scenarios
        rms, floor = r["head_rms_deg"], oracle["head_rms_deg"]
        ok = rms is not None and floor is not None and rms <= ratio_limit * floor and rms <= limit
        ratio_checks.append(
            {
                "scenario": r["scenario"],
                "head_rms_deg": rms,
                "oracle_rms_deg": floor,
                "ratio": (rms / floor) if rms is not None and floor else None,
                "ratio_limit": ratio_limit,
                "limit_deg": None if math.isinf(limit) else limit,
                "pass": bool(ok),
            }
        )
    checks["deep_head_rms_vs_oracle"] = check_all(ratio_checks, rows=ratio_checks)
    step_rows = [r for r in deep_rows if "gaze_steps" in tags.get(r["scenario"], set())]
    checks["deep_steps_settle_within_0_4_s"] = check(
        all(r["all_settled"] and r["max_settle_s"] is not None and r["max_settle_s"] <= 0.4 for r in step_rows)
        if step_rows
        else None,
        rows=[{"scenario": r["scenario"], "max_settle_s": r["max_settle_s"]} for r in step_rows],
    )
    if has_eyes:
        checks["deep_gaze_on_pursuit_within_targets"] = pursuit_gaze_check(deep_rows)
    shallow_checks = []
    for r in rows:
        if r["controller"] != "shallow_level_setpoint":
            continue
        if not ({"varying_shoulders", "fixed_tilt"} & tags.get(r["scenario"], set())):
            continue
        d = by.get((deep, r["scenario"]))
        if d is None or d["head_rms_deg"] is None:
            continue
        ratio = None if r["head_rms_deg"] is None else r["head_rms_deg"] / d["head_rms_deg"]
        worse = bool(r["collapsed"] or (ratio is not None and ratio >= 3))
        shallow_checks.append(
            {
                "scenario": r["scenario"],
                "collapsed": r["collapsed"],
                "head_rms_deg": r["head_rms_deg"],
                "ratio_to_deep": ratio,
                "pass": worse,
            }
        )
    checks["shallow_collapses_or_3x_worse"] = check_all(shallow_checks, rows=shallow_checks)
    checks.update(wagon_checks(rows, tags))
    one_ms = [r["realtime_factor"] for r in deep_rows if math.isclose(r["physics_dt_s"], 0.001)]
    checks["realtime_factor_ge_5"] = check(
        min(one_ms) >= 5.0 if one_ms else None, min_at_1ms=min(one_ms) if one_ms else None
    )
    checks["verdict"] = verdict(checks.values())
    return checks


PURSUIT_GAZE_RMS_DEG = {f"pursuit_{v}": EYE_TARGETS["pursuit_gaze_rms_deg"][v] for v in PURSUIT_SPEEDS_DEG_S}
"""Gaze error over every tick (saccades included) on the pursuit ramps: the oculomotor bench's targets
(`neckhead bench eyes`), here for the deep controller, whose head error the eyes must absorb. Gaze outside gaze
shifts is no target: any error above the saccade threshold starts a gaze shift, so it stays near 1° by design."""


def pursuit_gaze_check(deep_rows: list[dict[str, Any]]) -> dict[str, Any]:
    items = [
        {
            "scenario": r["scenario"],
            "gaze_all_rms_deg": r.get("gaze_all_rms_deg"),
            "limit_deg": PURSUIT_GAZE_RMS_DEG[r["scenario"]],
            "pass": r.get("gaze_all_rms_deg") is not None
            and r["gaze_all_rms_deg"] <= PURSUIT_GAZE_RMS_DEG[r["scenario"]],
        }
        for r in deep_rows
        if r["scenario"] in PURSUIT_GAZE_RMS_DEG
    ]
    return check_all(items, rows=items)


BASE_TOLERANCE_MM = 0.1
BASE_TOLERANCE_DEG = 0.05
"""Issue 15 §1: the driven base follows the scenario's path within these, at every physics step of every run."""
WAGON_TARGETS = ("wagon_bumps", "wagon_braking")
"""The wagon scenarios with a head-error target for the aggregated SdA (≤ 2° RMS and ≤ 1.3× the oracle)."""


def wagon_checks(rows: list[dict[str, Any]], tags: dict[str, set[str]]) -> dict[str, Any]:
    """Issue 15 §1's checks: the base tracks its path in every run; the aggregated SdA on the wagon targets."""
    tracked = [r for r in rows if r.get("base_error_max_mm") is not None]
    worst_mm = max((r["base_error_max_mm"] for r in tracked), default=None)
    worst_deg = max((r["base_error_max_deg"] for r in tracked), default=None)
    out: dict[str, Any] = {
        "base_follows_path_within_0_1_mm_0_05_deg": check(
            worst_mm <= BASE_TOLERANCE_MM and worst_deg <= BASE_TOLERANCE_DEG
            if worst_mm is not None and worst_deg is not None
            else None,
            rows=len(tracked),
            max_error_mm=worst_mm,
            max_error_deg=worst_deg,
        )
    }
    by = {(r["controller"], r["scenario"]): r for r in rows}
    wagon = []
    for name in WAGON_TARGETS:
        deep, oracle = by.get(("sda_aggregated", name)), by.get(("oracle", name))
        if deep is None or oracle is None or "wagon" not in tags.get(name, set()):
            continue
        rms, floor = deep["head_rms_deg"], oracle["head_rms_deg"]
        ok = not deep["collapsed"] and rms is not None and floor is not None and rms <= 2.0 and rms <= 1.3 * floor
        wagon.append(
            {
                "scenario": name,
                "head_rms_deg": rms,
                "oracle_rms_deg": floor,
                "ratio": (rms / floor) if rms is not None and floor else None,
                "pass": bool(ok),
            }
        )
    out["deep_wagon_head_rms_le_2_deg_and_1_3x_oracle"] = check_all(wagon, rows=wagon)
    return out


def run_bench(
    out: Path,
    *,
    sda: Path | None,
    state: Path | None,
    shallow: Path | None,
    scenario_refs: list[str] | None = None,
    workers: int = 2,
    dt2ms: bool = True,
    loop: LoopSettings | None = None,
    model_args: ModelArgs = (None, None, None),
) -> dict[str, Any]:
    """A third-party model (`model_args`) runs the scenarios scaled into its declared range, its desired head
    directions clamped to it (`biomech.registry.ModelRange`); the report says which model and range."""
    from neckhead.biomech.model import load_model
    from neckhead.biomech.registry import model_range

    model = load_model(*model_args)
    fit = model_range(model)
    loop = replace(loop or LoopSettings(), head_range_deg=fit.head_deg)
    scenarios = [load_scenario(s) for s in scenario_refs] if scenario_refs else list(library_scenarios())
    scenarios = [fitted_scenario(s, model, fit.scenario_factor) for s in scenarios]
    refs = scenario_refs or [s.name for s in scenarios]
    loop_kw = {k: v for k, v in loop.to_dict().items() if k != "setpoint"}
    jobs: list[tuple[str, str, str, dict[str, Any]]] = []
    specs = controller_specs(sda, state, shallow)
    for label, spec in specs:
        for ref in refs:
            jobs.append((label, spec, ref, loop_kw))
    if dt2ms and any(label == "sda_aggregated" for label, _ in specs):
        spec = dict(specs)["sda_aggregated"]
        for ref in refs:
            jobs.append(("sda_aggregated@2ms", spec, ref, {**loop_kw, "physics_dt_s": 0.002}))
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, workers), initializer=_init_worker, initargs=(model_args,)) as pool:
        for i, res in enumerate(pool.map(_run_one, jobs), start=1):
            results.append(res)
            r = _row(res)
            print(
                f"[{i}/{len(jobs)}] {r['controller']:>24} {r['scenario']:<22} head RMS {fmt(r['head_rms_deg'])} deg"
                f"{'  COLLAPSED' if r['collapsed'] else ''}  RTF {fmt(r['realtime_factor'], 1)}",
                flush=True,
            )
    rows = [_row(m) for m in results]
    report = {
        "bench": "sim",
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "workers": workers,
        },
        "loop": loop.to_dict(),
        "model": {
            "name": model.name,
            "source": model.source,
            "anatomy_hash": model.anatomy_hash,
            "range": fit.to_dict(),
        },
        "controllers": [{"label": label, "spec": spec} for label, spec in specs],
        "scenarios": [
            {"name": s.name, "duration_s": s.duration_s, "tags": list(s.tags), "description": s.description}
            for s in scenarios
        ],
        "wall_s": time.perf_counter() - t0,
        "rows": rows,
        "acceptance": acceptance(rows, scenarios, has_eyes=len(model.eye_actuator_ids) > 0),
        "table_markdown": table(rows),
        "matrix_markdown": matrix(rows),
    }
    plot_bench(results, rows, out.with_suffix(".png"))
    report["plot"] = str(out.with_suffix(".png"))
    return report


def plot_bench(results: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path) -> None:
    """Head-error RMS per scenario and controller (bars; collapsed runs hatched), and error traces of two scenarios."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["controller"], r["scenario"]): r for r in rows}
    fig, axes = plt.subplots(2, 1, figsize=(13, 9))
    ax = axes[0]
    width = 0.8 / max(1, len(controllers))
    for i, c in enumerate(controllers):
        vals, hatches = [], []
        for s in scenarios:
            r = by.get((c, s))
            vals.append(min(r["head_rms_deg"] or 0.0, 30.0) if r else 0.0)
            hatches.append(bool(r and r["collapsed"]))
        xs = np.arange(len(scenarios)) + i * width
        bars = ax.bar(xs, vals, width, label=c)
        for bar, h in zip(bars, hatches, strict=True):
            if h:
                bar.set_hatch("xx")
                bar.set_edgecolor("red")
    ax.set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2)
    ax.set_xticklabels(scenarios, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("head error RMS (deg, clipped at 30)")
    ax.set_title("closed-loop head error per scenario (hatched red = collapsed)")
    ax.legend(fontsize=7, ncol=4)
    ax.grid(axis="y", alpha=0.3)
    ax = axes[1]
    pick = next((s for s in scenarios if "varying" in s), scenarios[0])
    for m in results:
        if m["scenario"] == pick and "@" not in m["label"]:
            ax.plot(m["series"]["t_s"], m["series"]["head_error_deg"], label=m["label"], lw=1)
    ax.set_title(f"head error over time: {pick}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("head error (deg)")
    ax.set_ylim(0, 30)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
