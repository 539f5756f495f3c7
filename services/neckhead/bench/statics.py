"""`neckhead bench statics`: IK + static optimization speed and accuracy, QP solver comparison, pose hold.

Poses are random over the `paper` grid ranges (head yaw/pitch relative to the shoulders in [-50°, 50°],
shoulder pitch/roll on the 5° grid in [-25°, 25°]) and are visited in grid order (shoulders, then pitch, then
yaw), as a data-generation shard does, so the QP is warm-started from a neighbouring pose.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from neckhead.bench.report import fmt as _fmt
from neckhead.biomech.ik import PoseRangeError
from neckhead.biomech.model import NeckModel
from neckhead.biomech.reflex import ReflexGains, StretchReflex, hold_pose
from neckhead.biomech.statics import StaticOptimizer, StaticProblem, StaticsSettings

PAPER_HEAD_RANGE_DEG = 50.0
PAPER_SHOULDER_RANGE_DEG = 25.0
SHOULDER_STEP_DEG = 5.0


@dataclass(frozen=True)
class StaticsBenchConfig:
    samples: int = 20_000
    qp_compare_samples: int = 300
    hold_poses: int = 200
    hold_duration_s: float = 2.0
    hold_timestep_s: float = 0.001
    kick_sigma_rad_s: float = 0.05
    tilt_shoulders: bool = True
    head_range_deg: float = PAPER_HEAD_RANGE_DEG
    seed: int = 0
    pin_one_core: bool = True
    vs_opensim: bool = False
    opensim_frames: int = 200
    plot: Path | None = None


def paper_poses(n: int, rng: np.random.Generator, head_range_deg: float, tilt: bool) -> np.ndarray:
    """(n, 4) radians: yaw, pitch, shoulder pitch, shoulder roll; sorted in grid order."""
    yaw = rng.uniform(-head_range_deg, head_range_deg, n)
    pitch = rng.uniform(-head_range_deg, head_range_deg, n)
    grid = np.arange(-PAPER_SHOULDER_RANGE_DEG, PAPER_SHOULDER_RANGE_DEG + 1e-9, SHOULDER_STEP_DEG)
    sp = rng.choice(grid, n) if tilt else np.zeros(n)
    sr = rng.choice(grid, n) if tilt else np.zeros(n)
    order = np.lexsort((yaw, np.round(pitch), sr, sp))
    out: np.ndarray = np.radians(np.column_stack([yaw, pitch, sp, sr])[order])
    return out


def _percentiles(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {"n": 0}
    return {
        "n": int(values.size),
        "p50": float(np.percentile(values, 50)),
        "p90": float(np.percentile(values, 90)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
        "mean": float(np.mean(values)),
    }


def _pin_one_core() -> int | None:
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def run_statics_throughput(model: NeckModel, poses: np.ndarray, progress: bool = True) -> dict[str, Any]:
    """IK + statics + record for every pose, timed end to end; returns figures and the solved arrays."""
    opt = StaticOptimizer(model)
    n, nm = len(poses), model.n_muscles
    activations = np.zeros((n, nm))
    lengths = np.zeros((n, nm))
    residual = np.zeros(n)
    feasible = np.zeros(n, dtype=bool)
    qpos = np.zeros((n, model.mj.nq))
    in_range = np.ones(n, dtype=bool)
    t0 = time.perf_counter()
    for i, (yaw, pitch, sp, sr) in enumerate(
        tqdm(poses, desc="statics", unit="pose", disable=not progress, mininterval=1.0)
    ):
        try:
            res = opt.solve_pose(float(yaw), float(pitch), float(sp), float(sr))
        except PoseRangeError:
            in_range[i] = False
            continue
        activations[i] = res.activations
        lengths[i] = res.muscle_lengths
        residual[i] = res.residual_nm
        feasible[i] = res.feasible
        qpos[i] = res.qpos
    wall = time.perf_counter() - t0
    ok = in_range & feasible
    return {
        "samples": n,
        "wall_s": wall,
        "samples_per_s": n / wall,
        "us_per_sample": 1e6 * wall / n,
        "out_of_range": int((~in_range).sum()),
        "feasible_fraction": float(ok.sum() / max(1, in_range.sum())),
        "infeasible_poses_deg": np.degrees(poses[in_range & ~feasible]).round(2).tolist()[:50],
        "residual_nm_feasible_max": float(residual[ok].max()) if ok.any() else None,
        "residual_nm_infeasible": _percentiles(residual[in_range & ~feasible]),
        "activation_mean": float(activations[ok].mean()) if ok.any() else None,
        "_arrays": {"activations": activations, "qpos": qpos, "feasible": ok, "lengths": lengths},
    }


def _time_solver(opt: StaticOptimizer, problems: list[StaticProblem]) -> tuple[float, np.ndarray, int]:
    sols = []
    failures = 0
    t0 = time.perf_counter()
    for prob in problems:
        act, _res, feasible, _it = opt.solve_problem(prob)
        failures += not feasible
        sols.append(act)
    return (time.perf_counter() - t0) / len(problems), np.array(sols), failures


def compare_qp_solvers(model: NeckModel, poses: np.ndarray) -> dict[str, Any]:
    """DAQP (warm and cold) against OSQP and quadprog on identical QPs, with agreement."""
    builder = StaticOptimizer(model)
    problems = []
    for yaw, pitch, sp, sr in poses:
        try:
            problems.append(builder.problem(builder.pose_qpos(float(yaw), float(pitch)), float(sp), float(sr)))
        except PoseRangeError:
            continue
    out: dict[str, Any] = {"problems": len(problems)}
    ref = None
    for label, settings in (
        ("daqp_warm", StaticsSettings("daqp", warm_start=True)),
        ("daqp_cold", StaticsSettings("daqp", warm_start=False)),
        ("osqp", StaticsSettings("osqp")),
        ("quadprog", StaticsSettings("quadprog")),
    ):
        secs, sols, failures = _time_solver(StaticOptimizer(model, settings), problems)
        entry: dict[str, Any] = {"us_per_qp": 1e6 * secs, "infeasible_or_failed": failures}
        if ref is None:
            ref = sols
        else:
            entry["max_abs_diff_vs_daqp_warm"] = float(np.max(np.abs(sols - ref)))
        out[label] = entry
    for label in ("osqp", "quadprog", "daqp_cold"):
        out[label]["slowdown_vs_daqp_warm"] = out[label]["us_per_qp"] / out["daqp_warm"]["us_per_qp"]
    return out


def run_hold(
    model: NeckModel,
    arrays: dict[str, np.ndarray],
    poses: np.ndarray,
    cfg: StaticsBenchConfig,
    rng: np.random.Generator,
    progress: bool = True,
) -> dict[str, Any]:
    """Hold solved poses for cfg.hold_duration_s after a random joint-velocity kick, reflex off and on."""
    feasible_idx = np.flatnonzero(arrays["feasible"])
    model.mj.opt.timestep = cfg.hold_timestep_s  # a simulation setting (neck6d's file says 5 ms), reported below
    chosen = rng.choice(feasible_idx, size=min(cfg.hold_poses, len(feasible_idx)), replace=False)
    data = mujoco.MjData(model.mj)
    gains = ReflexGains()
    open_loop, closed, peaks, diverged_open = [], [], [], 0
    t0 = time.perf_counter()
    for i in tqdm(chosen, desc="hold", unit="pose", disable=not progress, mininterval=1.0):
        kick = rng.normal(0.0, cfg.kick_sigma_rad_s, len(model.neck_dofs))
        common: dict[str, Any] = {
            "shoulder_pitch_rad": float(poses[i, 2]),
            "shoulder_roll_rad": float(poses[i, 3]),
            "duration_s": cfg.hold_duration_s,
            "kick_qvel": kick,
            "data": data,
        }
        ol = hold_pose(model, arrays["qpos"][i], arrays["activations"][i], reflex=None, **common)
        cl = hold_pose(model, arrays["qpos"][i], arrays["activations"][i], reflex=StretchReflex(model, gains), **common)
        diverged_open += ol.diverged
        open_loop.append(180.0 if ol.diverged else ol.final_drift_deg)
        closed.append(180.0 if cl.diverged else cl.final_drift_deg)
        peaks.append(180.0 if cl.diverged else cl.peak_drift_deg)
    sim_s = 2 * len(chosen) * cfg.hold_duration_s
    return {
        "poses": len(chosen),
        "duration_s": cfg.hold_duration_s,
        "kick_sigma_rad_s": cfg.kick_sigma_rad_s,
        "timestep_s": model.mj.opt.timestep,
        "reflex_gains": gains.to_dict(),
        "open_loop_final_drift_deg": _percentiles(np.array(open_loop)),
        "open_loop_diverged": diverged_open,
        "reflex_final_drift_deg": _percentiles(np.array(closed)),
        "reflex_peak_drift_deg": _percentiles(np.array(peaks)),
        "realtime_factor": sim_s / (time.perf_counter() - t0),
        "open_loop_drifts_deg": np.round(open_loop, 6).tolist(),
        "reflex_drifts_deg": np.round(closed, 6).tolist(),
    }


OPENSIM_EQUAL_ASSUMPTIONS = StaticsSettings(passive_fibre_force=False, min_activation=0.01)
"""Our statics under OpenSim SO's assumptions: no passive fibre force, activations bounded below by 0.01 (its
Millard muscles' minimum control), and its default cost min sum(a^2) (activation exponent 2), which is ours too."""


def _ours_on_frames(
    model: NeckModel, joint_ids: list[int], coords: np.ndarray, settings: StaticsSettings
) -> tuple[np.ndarray, int, float]:
    """(activations (n, n_muscles), feasible frames, ms per frame): problem build + QP per frame, no IK."""
    m = model.mj
    opt = StaticOptimizer(model, settings)
    n = len(coords)
    ours = np.zeros((n, model.n_muscles))
    feasible = 0
    t0 = time.perf_counter()
    for i in range(n):
        qpos = m.qpos0.copy()
        for jid, value in zip(joint_ids, coords[i], strict=True):
            qpos[m.jnt_qposadr[jid]] = value
        model.apply_couplings(qpos)
        act, _res, ok, _ = opt.solve_problem(opt.problem(qpos))
        ours[i] = act
        feasible += ok
    return ours, feasible, 1e3 * (time.perf_counter() - t0) / n


def activation_correlations(ours: np.ndarray, peer: np.ndarray) -> list[float]:
    """Per-frame Pearson correlation of two (frames, muscles) activation arrays (frames where either is constant or
    not finite are skipped)."""
    out = []
    for a, b in zip(ours, peer, strict=True):
        keep = np.isfinite(a) & np.isfinite(b)
        if keep.sum() > 1 and np.std(a[keep]) > 0 and np.std(b[keep]) > 0:
            out.append(float(np.corrcoef(a[keep], b[keep])[0, 1]))
    return out


def _corr_summary(corr: list[float]) -> dict[str, Any]:
    if not corr:
        return {"frames": 0, "median": None, "p10": None, "min": None}
    c = np.asarray(corr)
    return {
        "frames": int(c.size),
        "median": float(np.median(c)),
        "p10": float(np.percentile(c, 10)),
        "min": float(c.min()),
    }


def run_vs_opensim(model: NeckModel, cfg: StaticsBenchConfig, rng: np.random.Generator) -> dict[str, Any]:
    """OpenSim's Static Optimization and ours on the same neck6d poses (independent coordinates), ms/frame.

    OpenSim's AnalyzeTool.run() calls initSystem() and assembles every frame, so its time per frame is reported two
    ways: the total of an n-frame run divided by n, and the marginal cost of one more frame, from a second run of
    MIN_FRAMES frames in the same process ((t_n - t_short) / (n - n_short)). Ours runs twice: in its default mode
    and under OpenSim's assumptions (`OPENSIM_EQUAL_ASSUMPTIONS`), each with its per-frame activation correlation
    to OpenSim's, so the speed-up line compares like with like.
    """
    from neckhead.bench.opensim_peer import MIN_FRAMES, marginal_ms_per_frame, run_opensim_static_optimization
    from neckhead.biomech.registry import neck6d_path

    osim = neck6d_path().parent / "osim" / "neck6d.osim"
    m = model.mj
    names = [
        m.joint(int(j)).name
        for j in model.chain_joint_ids
        if int(m.jnt_qposadr[j]) in set(model.independent_qadr.tolist())
    ]
    joint_ids = [m.joint(n).id for n in names]
    lo = np.array([m.jnt_range[j, 0] for j in joint_ids])
    hi = np.array([m.jnt_range[j, 1] for j in joint_ids])
    n = cfg.opensim_frames
    if n <= MIN_FRAMES:
        raise ValueError(f"opensim_frames must exceed {MIN_FRAMES} (the short run of the marginal timing)")
    # a slow quasi-static sweep (OpenSim takes accelerations from splines of the motion)
    phase = np.linspace(0.0, 2 * np.pi, n)[:, None] * rng.uniform(0.5, 1.5, len(names))[None, :]
    coords = 0.5 * (lo + hi) + 0.4 * (hi - lo) * np.sin(phase + rng.uniform(0, 2 * np.pi, len(names)))
    ours, feasible, ours_ms = _ours_on_frames(model, joint_ids, coords, StaticsSettings())
    equal, equal_feasible, equal_ms = _ours_on_frames(model, joint_ids, coords, OPENSIM_EQUAL_ASSUMPTIONS)
    with tempfile.TemporaryDirectory() as work:
        short = run_opensim_static_optimization(
            osim, dict(zip(names, coords[:MIN_FRAMES].T, strict=True)), Path(work) / "short"
        )
        peer = run_opensim_static_optimization(osim, dict(zip(names, coords.T, strict=True)), Path(work) / "long")
    marginal = marginal_ms_per_frame(short, peer)
    corr_default = _corr_summary(activation_correlations(ours, peer.activations))
    corr_equal = _corr_summary(activation_correlations(equal, peer.activations))
    return {
        "frames": n,
        "coordinates": names,
        "opensim_version": peer.opensim_version,
        "opensim_ms_per_frame": peer.ms_per_frame,
        "opensim_ms_per_frame_total": peer.ms_per_frame,
        "opensim_ms_per_frame_marginal": marginal,
        "opensim_short_run": {"frames": short.n_frames, "wall_s": short.wall_s},
        "opensim_all_solved": peer.all_solved,
        "opensim_unsolved_frames": list(peer.unsolved_frames),
        "neckhead_ms_per_frame": ours_ms,
        "neckhead_feasible_frames": feasible,
        "speedup_vs_opensim": peer.ms_per_frame / ours_ms,
        "speedup_vs_opensim_marginal": marginal / ours_ms,
        "activation_correlation_median": corr_default["median"],
        "activation_correlation": corr_default,
        "equal_assumptions": {
            "settings": OPENSIM_EQUAL_ASSUMPTIONS.to_dict(),
            "neckhead_ms_per_frame": equal_ms,
            "neckhead_feasible_frames": equal_feasible,
            "speedup_vs_opensim_total": peer.ms_per_frame / equal_ms,
            "speedup_vs_opensim_marginal": marginal / equal_ms,
            "activation_correlation": corr_equal,
        },
        "note": "OpenSim's time is AnalyzeTool.run() (its initSystem and every frame's assembly included: 'total'); "
        "'marginal' is the cost of one more frame. The default mode counts passive fibre force and lets "
        "activations reach 0; the equal-assumptions mode drops passive fibre force and bounds activations "
        "below by 0.01, as OpenSim's SO does (both minimize sum(a^2)). The MuJoCo conversion also moves joint "
        "centres and drops bushings (NOTES.md), so even equal assumptions need not give equal activations.",
    }


def run_statics_bench(
    model: NeckModel, cfg: StaticsBenchConfig, log: Callable[[str], None] = print, progress: bool = True
) -> dict[str, Any]:
    """The whole benchmark on one core (the affinity is restored afterwards)."""
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    try:
        return _run_statics_bench(model, cfg, log, progress)
    finally:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)


def _run_statics_bench(
    model: NeckModel, cfg: StaticsBenchConfig, log: Callable[[str], None], progress: bool
) -> dict[str, Any]:
    rng = np.random.default_rng(cfg.seed)
    cpu = _pin_one_core() if cfg.pin_one_core else None
    poses = paper_poses(cfg.samples, rng, cfg.head_range_deg, cfg.tilt_shoulders)
    log(f"statics: {cfg.samples} poses on {model.name}")
    throughput = run_statics_throughput(model, poses, progress)
    arrays = throughput.pop("_arrays")
    log(f"  {throughput['samples_per_s']:.0f} samples/s, feasible {100 * throughput['feasible_fraction']:.2f} %")
    qp = compare_qp_solvers(
        model, poses[rng.choice(len(poses), min(cfg.qp_compare_samples, len(poses)), replace=False)]
    )
    log(
        f"  QP: daqp {qp['daqp_warm']['us_per_qp']:.0f} us, osqp x{qp['osqp']['slowdown_vs_daqp_warm']:.1f}, "
        f"quadprog x{qp['quadprog']['slowdown_vs_daqp_warm']:.1f}"
    )
    hold = run_hold(model, arrays, poses, cfg, rng, progress)
    log(
        f"  hold: reflex p90 {hold['reflex_final_drift_deg'].get('p90', float('nan')):.4f} deg, "
        f"max {hold['reflex_final_drift_deg'].get('max', float('nan')):.4f} deg"
    )
    result: dict[str, Any] = {
        "benchmark": "statics",
        "model": model.info() | {"muscle_order": None, "bodies": None},
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "pinned_cpu": cpu,
            "cpus": os.cpu_count(),
        },
        "config": cfg.__dict__,
        "solver_settings": StaticsSettings().to_dict(),
        "statics": throughput,
        "qp_solvers": qp,
        "hold": hold,
    }
    if cfg.vs_opensim:
        result["vs_opensim"] = run_vs_opensim(model, cfg, rng)
        vs = result["vs_opensim"]
        eq = vs["equal_assumptions"]
        log(
            f"  OpenSim {vs['opensim_ms_per_frame_total']:.1f} ms/frame total, "
            f"{vs['opensim_ms_per_frame_marginal']:.1f} marginal; ours {vs['neckhead_ms_per_frame']:.3f} ms/frame "
            f"(x{vs['speedup_vs_opensim']:.0f} total, x{vs['speedup_vs_opensim_marginal']:.0f} marginal; activation r "
            f"{_fmt(vs['activation_correlation']['median'], 3)}), equal assumptions {eq['neckhead_ms_per_frame']:.3f} "
            f"ms/frame (x{eq['speedup_vs_opensim_marginal']:.0f} marginal; r "
            f"{_fmt(eq['activation_correlation']['median'], 3)})"
        )
    result["summary"] = {
        "samples_per_s": throughput["samples_per_s"],
        "feasible_fraction": throughput["feasible_fraction"],
        "residual_nm_feasible_max": throughput["residual_nm_feasible_max"],
        "osqp_slowdown": qp["osqp"]["slowdown_vs_daqp_warm"],
        "hold_reflex_p90_deg": hold["reflex_final_drift_deg"].get("p90"),
        "hold_reflex_max_deg": hold["reflex_final_drift_deg"].get("max"),
        "hold_open_loop_p50_deg": hold["open_loop_final_drift_deg"].get("p50"),
    }
    if cfg.plot is not None:
        from neckhead.bench.plots import plot_statics

        plot_statics(result, arrays, poses, cfg.plot)
        log(f"  plot: {cfg.plot}")
    return result
