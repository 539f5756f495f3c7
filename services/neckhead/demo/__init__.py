"""`make demo`: build the model, solve and hold a sweep of poses, then generate a training set on the data farm.

The farm runs on its embedded default (no broker to install: kombu's filesystem transport, real Celery worker
processes, one per core) unless `NECKHEAD_BROKER_URL` points at a Redis. Then a small SdA is trained on that
dataset, given one round of closed-loop aggregation, and evaluated in the gaze-tracking loop on a scenario with
moving shoulders next to the oracle and the reflex alone. Last, the model is served by the inference API and
drives a live session of the simulation service, seen in the browser viewer (`neckhead.demo.viewer`).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from neckhead.biomech.model import builtin_model
from neckhead.biomech.reflex import ReflexGains, StretchReflex, hold_pose
from neckhead.biomech.statics import StaticOptimizer

DEMO_DATA = Path("out") / "demo-data"
DEMO_RUN = Path("out") / "demo-run"


DEMO_SHOT = Path("out") / "demo-viewer.png"


def run_demo(
    quick: bool = False, data_dir: Path = DEMO_DATA, run_dir: Path = DEMO_RUN, viewer_shot: Path | None = DEMO_SHOT
) -> int:
    t0 = time.perf_counter()
    model = builtin_model()
    info = model.info()
    print(
        f"model {info['model']}: {info['muscles']['total']} muscles {info['muscles']['by_layer']}, "
        f"{info['n_ball_joints']} ball joints / {info['neck_dofs']} DOF, eyes {info['eyes']['dofs']} DOF, "
        f"anatomy {info['anatomy_hash'][:12]} (built in {time.perf_counter() - t0:.2f} s)"
    )
    opt = StaticOptimizer(model)
    step = 25.0 if quick else 12.5
    angles = np.arange(-50.0, 50.0 + 1e-9, step)
    tilts = [(0.0, 0.0), (20.0, 0.0), (-20.0, 0.0), (0.0, 20.0)]
    rng = np.random.default_rng(0)
    gains = ReflexGains()
    print(
        f"\n{'shoulders (pitch, roll)':>24} {'poses':>6} {'feasible':>9} {'max residual N·m':>17} "
        f"{'mean act':>9} {'hold drift p90 °':>17} {'max °':>7}"
    )
    t1 = time.perf_counter()
    solved = 0
    for sp_deg, sr_deg in tilts:
        sp, sr = math.radians(sp_deg), math.radians(sr_deg)
        results = [opt.solve_pose(math.radians(y), math.radians(p), sp, sr) for p in angles for y in angles]
        solved += len(results)
        feasible = [r for r in results if r.feasible]
        holds = [
            hold_pose(
                model,
                r.qpos,
                r.activations,
                shoulder_pitch_rad=sp,
                shoulder_roll_rad=sr,
                duration_s=2.0,
                kick_qvel=rng.normal(0, 0.05, len(model.neck_dofs)),
                reflex=StretchReflex(model, gains),
            ).final_drift_deg
            for r in feasible[:: max(1, len(feasible) // (4 if quick else 10))]
        ]
        resid = max((r.residual_nm for r in feasible), default=float("nan"))
        print(
            f"{f'({sp_deg:+.0f}°, {sr_deg:+.0f}°)':>24} {len(results):6d} {len(feasible):9d} {resid:17.1e} "
            f"{np.mean([r.activations.mean() for r in feasible]):9.3f} {np.percentile(holds, 90):17.4f} "
            f"{max(holds):7.4f}"
        )
    elapsed = time.perf_counter() - t1
    print(
        f"\n{solved} poses solved (IK + static optimization) and a sample held 2 s after a kick with the "
        f"stretch reflex (kp {gains.kp:g}, kd {gains.kd:g}) in {elapsed:.1f} s"
    )
    status = generate_dataset("tiny" if quick else "small", data_dir)
    if status != 0:
        return status
    model_dir = train_small_model(data_dir, run_dir, quick)
    return 0 if viewer_shot is None else open_the_viewer(model_dir, viewer_shot)


def open_the_viewer(model_dir: Path, shot: Path) -> int:
    """Serve the model, run a live session through the inference API, drag the doll in the viewer, save a picture."""
    import tempfile

    from neckhead.demo.viewer import DRAG_DEG, ViewerUnavailableError, show_in_viewer

    print(
        f"\nlive: {model_dir} behind the inference API, driving a session of the simulation service, in the "
        f"browser viewer (headless chromium); dragging the doll {DRAG_DEG:g}° to the left ..."
    )
    try:
        with tempfile.TemporaryDirectory(prefix="neckhead-demo-") as work:
            r = show_in_viewer(model_dir, shot, Path(work))
    except ViewerUnavailableError as exc:
        print(f"viewer step skipped: {exc}")
        return 1
    print(
        f"the head turned from {r['head_yaw_before_deg']:+.1f}° to {r['head_yaw_after_deg']:+.1f}° (head error now "
        f"{r['head_error_deg']:.1f}°, {r['frames_received']:.0f} frames received); screenshot {shot}"
    )
    print(
        f"open it yourself: `neckhead serve --model {model_dir} --port 8000` and `neckhead sim --controller "
        f"http://127.0.0.1:8000/{r['model']}`, then http://127.0.0.1:8100/"
    )
    return 0


def train_small_model(data_dir: Path, run_dir: Path, quick: bool) -> Path:
    """A small SdA (2 x 400: layer-wise denoising pretraining, then fine-tuning) on a one-minute schedule, exported
    to ONNX; the paper's 5 x 400 needs the longer `fast` preset (Fig. 4: deep sigmoid nets start slowly)."""
    import shutil

    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    pairs = 20_000 if quick else 200_000
    cfg = preset_config(
        "sda",
        "fast",
        hidden=(400, 400),
        pairs_per_epoch=pairs,
        finetune_max_epochs=2 if quick else 5,
        finetune_lr=5e-3,
        val_pairs=10_000,
        test_pairs=10_000,
        time_cap_s=180.0,
    )
    print(
        f"\ntrainer: SdA {'x'.join(str(h) for h in cfg.hidden)}, pretraining 1 epoch/layer then fine-tuning "
        f"{cfg.finetune_max_epochs} epochs of {pairs:,} pairs -> {run_dir}"
    )
    if run_dir.exists():
        shutil.rmtree(run_dir)
    result = train_run(str(data_dir), run_dir, cfg)
    m = result.metrics
    print(
        f"test activation RMSE {m['test_rmse']:.4f} (level shoulders {m['test_rmse_level_shoulders']:.4f}, "
        f"tilted {m['test_rmse_tilted_shoulders']:.4f}) in {result.wall_s:.0f} s; model {run_dir / 'model.onnx'} "
        f"+ card {run_dir / 'model.json'}"
    )
    return evaluate_in_the_loop(data_dir, run_dir, quick)


def evaluate_in_the_loop(data_dir: Path, run_dir: Path, quick: bool) -> Path:
    """One aggregation round (skipped with --quick), then the closed loop on a scenario: a metrics table. Returns
    the best model's directory (the aggregated one when there is one)."""
    from neckhead.control.aggregate import AggregateSettings, aggregate
    from neckhead.control.controllers import onnx_controller
    from neckhead.control.evaluate import rollout_metrics
    from neckhead.simulation.loop import (
        ClosedLoop,
        LoopSettings,
        OracleController,
        ReflexOnlyController,
        VoluntaryController,
    )
    from neckhead.simulation.scenario import load_scenario

    model = builtin_model()
    controllers: list[tuple[str, VoluntaryController]] = [
        ("oracle", OracleController()),
        ("reflex alone", ReflexOnlyController(model.n_muscles)),
        ("SdA (static pairs)", onnx_controller(run_dir, model)),
    ]
    best = run_dir
    if not quick:
        print(
            "\nclosed-loop aggregation: 1 round on 4 random scenarios (roll out, label with the static optimum, "
            "fine-tune)"
        )
        agg = aggregate(
            run_dir, str(data_dir), model, AggregateSettings(rounds=1, scenarios_per_round=4, scenario_duration_s=8.0)
        )
        controllers.append(("SdA aggregated", onnx_controller(agg.final_dir, model)))
        best = agg.final_dir
    scenario = load_scenario("varying_shoulders")
    until = 3.0 if quick else None
    print(
        f"\nclosed loop: scenario {scenario.name} (both shoulder axes within ±25°, the doll moving), "
        f"{until or scenario.duration_s:g} s, 1 ms physics, 100 Hz control"
    )
    print(
        f"{'controller':>20} {'head RMS°':>10} {'p95°':>6} {'max°':>6} {'gaze RMS°':>10} {'collapsed':>10} "
        f"{'real-time x':>12}"
    )
    for label, controller in controllers:
        rollout = ClosedLoop(model, controller, LoopSettings()).run(scenario, until_s=until)
        m = rollout_metrics(rollout, scenario)
        he, ge = m["head_error_deg"], m["gaze_error_deg"]
        collapsed = f"{m['collapse_time_s']:.1f} s" if m["collapsed"] else "no"
        print(
            f"{label:>20} {_fmt(he['rms']):>10} {_fmt(he['p95']):>6} {_fmt(he['max']):>6} {_fmt(ge['rms']):>10} "
            f"{collapsed:>10} {m['realtime_factor']:>12.1f}"
        )
    print(
        "next: `neckhead train --data out/paper --out RUN --aggregate 2` after `neckhead datagen --grid paper "
        "--out out/paper`, then `neckhead bench sim --sda RUN --out out/sim.json`"
    )
    return best


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def generate_dataset(grid_name: str, out: Path) -> int:
    """The farm end to end on the given grid; a finished dataset in `out` is reused (nothing recomputed)."""
    from neckhead.data.grid import GRIDS
    from neckhead.data.reader import Dataset
    from neckhead.datagen.coordinator import run_job
    from neckhead.datagen.core import JobSpec, ModelRef
    from neckhead.datagen.settings import DatagenSettings

    model = builtin_model()
    grid = GRIDS[grid_name]
    settings = DatagenSettings()
    workers = os.cpu_count() or 1
    spec = JobSpec(grid, ModelRef.of(model, None, None, None), StaticOptimizer(model).settings)
    print(
        f"\ndata farm: grid {grid.name} ({grid.n_poses:,} poses in {len(grid.shards())} shards) -> {out}, "
        f"{workers} worker processes, broker {'embedded' if settings.embedded else settings.broker_url}"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    report = run_job(spec, model, str(out), settings, workers)
    dataset = Dataset(str(out))
    totals = dataset.manifest["totals"]
    print(
        f"{report.status}: {totals['poses_committed']:,} poses ({totals['feasible']:,} feasible, "
        f"{totals['infeasible']:,} infeasible), {totals['bytes'] / 1e6:.0f} MB; computed {report.poses_computed:,} "
        f"poses in {report.wall_s:.1f} s ({report.poses_per_s:,.0f} poses/s)"
    )
    train = dataset.load(["activations"], split="train")["activations"]
    print(
        f"reader: train split {len(train):,} feasible samples x {train.shape[1]} activations; "
        f"`neckhead datagen status {out}` for details"
    )
    return 0 if report.status == "complete" else 1
