"""The `neckhead` command: thin wrappers over the core; every failure is a clear message and exit code 2."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from neckhead import __version__


class CliError(Exception):
    """A user-facing error: printed without a traceback."""


def _write_atomic(path: Path, text: str) -> None:
    """Write next to the target and rename, so a failure never leaves a partial file."""
    path = path.resolve()
    if not path.parent.is_dir():
        raise CliError(f"output directory does not exist: {path.parent}")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _finite(value: str) -> float:
    try:
        number = float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from exc
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"must be finite, got {value!r}")
    return number


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mjcf", type=Path, help="third-party MJCF instead of the built-in neck72")
    p.add_argument("--head-body", help="head body name in --mjcf")
    p.add_argument("--base-body", help="shoulder-base body name in --mjcf")


def _model(args: argparse.Namespace) -> Any:
    from neckhead.biomech.model import load_model

    return load_model(args.mjcf, args.head_body, args.base_body)


def cmd_model_info(args: argparse.Namespace) -> int:
    info = _model(args).info()
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        m = info["muscles"]
        print(f"{info['model']}: {m['total']} muscles {m['by_layer'] or ''}, {info['n_ball_joints']} ball joints, "
              f"{info['neck_dofs']} neck DOF ({info['independent_dofs']} independent), eyes {info['eyes']['dofs']} DOF")
        print(f"anatomy hash {info['anatomy_hash']}")
        for fix in info["compat_fixes"]:
            print(f"compat: {fix}")
    return 0


def cmd_model_export(args: argparse.Namespace) -> int:
    model = _model(args)
    _write_atomic(args.out, model.xml)
    print(f"wrote {args.out} ({model.name}, anatomy {model.anatomy_hash[:12]}); view: python -m mujoco.viewer "
          f"--mjcf {args.out}")
    return 0


def cmd_solve(args: argparse.Namespace) -> int:
    from neckhead.biomech.reflex import ReflexGains, StretchReflex, hold_pose
    from neckhead.biomech.statics import StaticOptimizer, StaticsSettings

    model = _model(args)
    opt = StaticOptimizer(model, StaticsSettings(solver=args.solver))
    sp, sr = math.radians(args.shoulder_pitch_deg), math.radians(args.shoulder_roll_deg)
    res = opt.solve_pose(math.radians(args.yaw_deg), math.radians(args.pitch_deg), sp, sr)
    out: dict[str, Any] = {
        "model": model.name, "anatomy_hash": model.anatomy_hash,
        "yaw_deg": args.yaw_deg, "pitch_deg": args.pitch_deg,
        "shoulder_pitch_deg": args.shoulder_pitch_deg, "shoulder_roll_deg": args.shoulder_roll_deg,
        "head_world_yaw_deg": math.degrees(res.head_yaw_world_rad),
        "head_world_pitch_deg": math.degrees(res.head_pitch_world_rad),
        "feasible": res.feasible, "residual_nm": res.residual_nm,
        "activations": dict(zip(model.muscle_names, res.activations.round(6).tolist(), strict=True)),
        "muscle_lengths_m": res.muscle_lengths.round(6).tolist(),
        "qpos": res.qpos.tolist(),
    }
    if args.hold_s > 0:
        gains = ReflexGains(args.kp, args.kd)
        held = hold_pose(model, res.qpos, res.activations, shoulder_pitch_rad=sp, shoulder_roll_rad=sr,
                         duration_s=args.hold_s, reflex=StretchReflex(model, gains))
        out["hold"] = {"duration_s": args.hold_s, "reflex": gains.to_dict(),
                       "final_drift_deg": held.final_drift_deg, "peak_drift_deg": held.peak_drift_deg}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        active = sorted(out["activations"].items(), key=lambda kv: -kv[1])[:8]
        print(f"{'feasible' if res.feasible else 'INFEASIBLE'}, residual {res.residual_nm:.2e} N·m; "
              f"head in world: yaw {out['head_world_yaw_deg']:.2f}°, pitch {out['head_world_pitch_deg']:.2f}°")
        print("most active: " + ", ".join(f"{n} {a:.3f}" for n, a in active))
        if "hold" in out:
            print(f"hold {args.hold_s:g} s with reflex: drift {out['hold']['final_drift_deg']:.4f}°")
    return 0 if res.feasible else 1


def cmd_bench_statics(args: argparse.Namespace) -> int:
    from neckhead.bench.statics import StaticsBenchConfig, run_statics_bench

    model = _model(args)
    if args.vs_opensim:
        from neckhead.bench.opensim_peer import INSTALL_HINT, opensim_available

        if not opensim_available():
            raise CliError(f"--vs-opensim needs OpenSim: {INSTALL_HINT}")
        if model.name != "neck6d":
            raise CliError("--vs-opensim compares on neck6d: pass --mjcf .../neck6d.xml --head-body skull "
                           "--base-body spine")
    tilt = args.mjcf is None if args.tilt is None else args.tilt
    cfg = StaticsBenchConfig(samples=args.samples, hold_poses=args.hold_poses, tilt_shoulders=tilt,
                             head_range_deg=args.head_range_deg, seed=args.seed, vs_opensim=args.vs_opensim,
                             plot=args.out.with_suffix(".png"))
    result = run_statics_bench(model, cfg)
    _write_atomic(args.out, json.dumps(result, indent=2, default=_json_default))
    print(json.dumps(result["summary"], indent=2))
    print(f"wrote {args.out}")
    return 0


def cmd_bench_datagen(args: argparse.Namespace) -> int:
    from neckhead.bench.datagen import DatagenBenchConfig, run_datagen_bench

    broker = args.broker or os.environ.get("NECKHEAD_BROKER_URL") or "redis://127.0.0.1:6379/0"
    cfg = DatagenBenchConfig(broker_url=broker, workers=args.workers, grid=args.grid, keep_dir=args.keep,
                             plot=args.out.with_suffix(".png"))
    result = run_datagen_bench(cfg)
    _write_atomic(args.out, json.dumps(result, indent=2, default=_json_default))
    print(json.dumps(result["summary"], indent=2))
    print(f"wrote {args.out}")
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    import tempfile

    from neckhead.bench.train import Fig4Config, StaticAccuracyConfig, fig4_curves, static_accuracy

    result: dict[str, Any] = {"data": str(args.data)}
    if args.model is not None:
        print(f"static accuracy of {args.model} on {args.pairs} test pairs ...")
        result["static_accuracy"] = static_accuracy(args.model, str(args.data), StaticAccuracyConfig(pairs=args.pairs))
        sa = result["static_accuracy"]
        print(f"  network: median {sa['network']['median_deg']:.3f}°, p95 {sa['network']['p95_deg']:.3f}°; "
              f"oracle median {sa['oracle']['median_deg']:.3f}°")
        metrics_file = args.model / "metrics.json"
        result["model_metrics"] = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    if args.paper_timing:
        from neckhead.bench.train import paper_preset_timing

        print("timing the paper preset (SGD, batch 32, one thread) per layer ...")
        result["paper_preset_timing"] = paper_preset_timing(str(args.data))
        print(f"  pretraining projected to {result['paper_preset_timing']['pretraining_projected_h']:.1f} h")
    if args.fig4:
        cfg = Fig4Config(pairs_per_epoch=args.pairs_per_epoch, finetune_epochs=args.epochs)
        print(f"Fig. 4: depths {cfg.depths}, with/without pretraining, {cfg.finetune_epochs} epochs of "
              f"{cfg.pairs_per_epoch:,} pairs ...")
        with tempfile.TemporaryDirectory(prefix="neckhead-fig4-") as work:
            result["fig4"] = fig4_curves(str(args.data), cfg, Path(work))
        from neckhead.bench.plots import plot_fig4

        plot_fig4(result["fig4"], args.out.with_suffix(".png"))
    _write_atomic(args.out, json.dumps(result, indent=2, default=_json_default))
    print(f"wrote {args.out}")
    return 0


def _json_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def _datagen_settings(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError

    from neckhead.datagen.settings import DatagenSettings

    overrides: dict[str, Any] = {}
    if getattr(args, "broker", None):
        overrides["broker_url"] = None if args.broker == "embedded" else args.broker
    try:
        return DatagenSettings(**overrides)
    except ValidationError as exc:
        raise CliError(f"invalid settings: {exc.errors()[0]['msg']}") from exc


def _print_report(report: Any, as_json: bool) -> int:
    if as_json:
        print(json.dumps(report.to_dict(), indent=2, default=_json_default))
    else:
        print(f"{report.status}: {report.shards_committed}/{report.shards_total} shards, {report.poses:,} poses in "
              f"{report.out} (job {report.job_id}); computed {report.poses_computed:,} poses in {report.wall_s:.1f} s "
              f"= {report.poses_per_s:,.0f} poses/s on {report.workers} local worker process(es), broker "
              f"{report.broker}")
        for dead in report.dead_letters:
            print(f"dead-lettered {dead['name']} after {dead['attempts']} attempt(s): {dead['reason']}: "
                  f"{dead['error']}")
        if report.status != "complete":
            print(f"incomplete: fix the cause, then run `neckhead datagen resume {report.out}`")
    return 0 if report.status == "complete" else 1


def cmd_datagen(args: argparse.Namespace) -> int:
    from neckhead.biomech.statics import StaticsSettings
    from neckhead.data.grid import parse_grid
    from neckhead.datagen.coordinator import run_job
    from neckhead.datagen.core import JobSpec, ModelRef

    if args.grid is None or args.out is None:
        raise CliError("datagen needs --grid and --out (or a subcommand: status, resume)")
    grid = parse_grid(args.grid)
    settings = _datagen_settings(args)
    model = _model(args)
    spec = JobSpec(grid, ModelRef.of(model, args.mjcf, args.head_body, args.base_body), StaticsSettings())
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    print(f"datagen: grid {grid.name} ({grid.n_poses:,} poses, {len(grid.shards())} shards), model {model.name}, "
          f"job {spec.job_id}, broker {'embedded' if settings.embedded else settings.broker_url}, {workers} local "
          "worker process(es)", file=sys.stderr)
    report = run_job(spec, model, str(args.out), settings, workers, show_progress=not args.quiet)
    return _print_report(report, args.json)


def cmd_datagen_resume(args: argparse.Namespace) -> int:
    from neckhead.datagen.coordinator import resume_job

    settings = _datagen_settings(args)
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    report = resume_job(str(args.dir), settings, workers, show_progress=not args.quiet)
    return _print_report(report, args.json)


def cmd_datagen_status(args: argparse.Namespace) -> int:
    from neckhead.datagen.coordinator import job_status

    status = job_status(str(args.dir), _datagen_settings(args), verify=args.verify)
    if args.json:
        print(json.dumps(status, indent=2))
    else:
        print(f"{status['out']}: job {status['job_id']}, grid {status['grid']}, manifest {status['manifest_status']}; "
              f"{status['shards_committed']}/{status['shards']} shards, {status['poses_committed']:,}/"
              f"{status['poses']:,} poses, {len(status['dead_letters'])} dead-lettered")
        farm = status["farm"]
        if "error" in farm:
            print(f"farm: {farm['error']}")
        else:
            live = farm.get("live", {})
            rate = f", last run {live['state']} at {float(live['poses_per_s']):,.0f} poses/s" \
                if live.get("poses_per_s") else ""
            print(f"farm ({farm['broker']}): {farm['running']} running, {len(farm['workers_alive'])} worker "
                  f"process(es) alive{rate}")
        for problem in status.get("verify_problems", []):
            print(f"verify: {problem}")
    bad = status.get("verify_problems")
    return 1 if bad else 0


def cmd_worker(args: argparse.Namespace) -> int:
    settings = _datagen_settings(args)
    if args.check:
        import socket

        from neckhead.datagen.coordinator import check_broker

        host = socket.gethostname()
        alive = [w for w in check_broker(settings).snapshot("-").workers if w.startswith(f"{host}:")]
        print(f"{len(alive)} pool process(es) of this host heartbeating: {', '.join(alive) or 'none'}")
        return 0 if alive else 1
    from neckhead.datagen.app import WORKER_ENV, create_app

    os.environ.update({**settings.env(), **WORKER_ENV})

    app = create_app(settings)
    concurrency = args.concurrency or os.cpu_count() or 1
    argv = ["worker", "--pool", "prefork", "--concurrency", str(concurrency), "--queues", settings.queue,
            "--loglevel", args.loglevel]
    if settings.embedded:
        argv += ["--without-mingle", "--without-gossip"]
    app.worker_main(argv)
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    overrides: dict[str, Any] = {"seed": args.seed, "threads": args.threads, "device": args.device}
    for name in ("pairs_per_epoch", "pretrain_epochs_per_layer", "finetune_max_epochs", "batch_size"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    if args.time_cap_min is not None:
        overrides["time_cap_s"] = 60.0 * args.time_cap_min
    cfg = preset_config(args.arch, args.preset, **overrides)
    if args.resume and args.aggregate and (args.out / "model.json").is_file():
        # a finished run: only its aggregation rounds are left to do
        from neckhead.modelcard.card import read_card

        card = read_card(args.out / "model.json")
        summary: dict[str, Any] = {"run": str(args.out), "arch": card["arch"], "preset": card["preset"],
                                   "test_rmse": card["metrics"].get("test_rmse"), "trained": "earlier",
                                   "onnx_sha256": card["onnx"]["sha256"]}
    else:
        result = train_run(str(args.data), args.out, cfg, resume=args.resume, progress=not args.quiet,
                           verify_data=not args.no_verify)
        m = result.metrics
        summary = {"run": str(result.run_dir), "arch": cfg.arch, "preset": cfg.preset,
                   "wall_s": round(result.wall_s, 1), "test_rmse": m["test_rmse"],
                   "test_rmse_level_shoulders": m["test_rmse_level_shoulders"],
                   "test_rmse_tilted_shoulders": m["test_rmse_tilted_shoulders"], "time_capped": m["time_capped"],
                   "epochs": m["epochs"], "onnx_sha256": result.card["onnx"]["sha256"]}
    model_dir = args.out
    if args.aggregate:
        from neckhead.control.aggregate import AggregateSettings, aggregate

        agg = aggregate(args.out, str(args.data), _model(args),
                        AggregateSettings(rounds=args.aggregate, scenarios_per_round=args.aggregate_scenarios,
                                          scenario_duration_s=args.aggregate_duration_s, seed=args.seed))
        model_dir = agg.final_dir
        summary["aggregated"] = {"model": str(agg.final_dir), "rounds": len(agg.rounds), "wall_s": round(agg.wall_s, 1),
                                 "states": agg.rounds[-1]["total_states"],
                                 "rollout_head_error_rms_deg_by_round": [r["rollout_head_error_rms_deg_mean"]
                                                                         for r in agg.rounds]}
    if args.register is not None:
        from neckhead.modelcard.registry import Registry

        version = Registry(args.register).register(model_dir, args.name or f"{cfg.arch}-{cfg.preset}")
        summary["registered"] = f"{version.name}@v{version.version}"
    print(json.dumps(summary, indent=2))
    return 0


def _loop_settings(args: argparse.Namespace) -> Any:
    from neckhead.simulation.loop import LoopSettings

    return LoopSettings(physics_dt_s=args.dt_s, control_hz=args.control_hz, kp=args.kp, kd=args.kd,
                        look_ahead_deg=args.look_ahead_deg)


def _add_loop_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt-s", type=_finite, default=0.001, help="physics step (s)")
    p.add_argument("--control-hz", type=_finite, default=100.0, help="voluntary control rate")
    p.add_argument("--kp", type=_finite, default=50.0, help="reflex length gain")
    p.add_argument("--kd", type=_finite, default=2.0, help="reflex velocity gain")
    p.add_argument("--look-ahead-deg", type=_finite, default=10.0, help="bound on the egocentric error input")


def cmd_eval(args: argparse.Namespace) -> int:
    from neckhead.control.controllers import build_controller
    from neckhead.control.evaluate import evaluate, loop_settings_for, plot_rollout
    from neckhead.simulation.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    model = _model(args)
    controller = build_controller(args.controller, model)
    settings = loop_settings_for(controller, _loop_settings(args), scenario, args.setpoint)
    metrics, rollout = evaluate(model, controller, scenario, settings)
    _write_atomic(args.out, json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    plot = args.plot or args.out.with_suffix(".png")
    plot_rollout(rollout, metrics, plot)
    he, ge = metrics["head_error_deg"], metrics["gaze_error_deg"]
    print(f"{metrics['scenario']} with {metrics['controller']['name']}: head error RMS {_num(he['rms'])} / p95 "
          f"{_num(he['p95'])} / max {_num(he['max'])} deg, gaze RMS {_num(ge['rms'])} deg, "
          + (f"COLLAPSED at {metrics['collapse_time_s']:.2f} s ({metrics['collapse_reason']})"
             if metrics["collapsed"] else "no collapse")
          + f", real-time factor {metrics['realtime_factor']:.1f}; wrote {args.out} and {plot}")
    return 0


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from neckhead.bench.sim import run_bench

    report = run_bench(args.out, sda=args.sda, state=args.state, shallow=args.shallow, scenario_refs=args.scenario,
                       workers=args.workers, dt2ms=args.dt2ms, loop=_loop_settings(args))
    _write_atomic(args.out, json.dumps(report, indent=2, default=_json_default, allow_nan=False) + "\n")
    print(report["table_markdown"])
    for name, check in report["acceptance"].items():
        if isinstance(check, dict):
            print(f"{name}: {'PASS' if check.get('pass') else 'FAIL'}")
    print(f"wrote {args.out} and {report['plot']} ({report['wall_s']:.0f} s)")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from neckhead.inference.server import run
    from neckhead.inference.settings import InferenceSettings

    overrides: dict[str, Any] = {}
    for flag, name in (("model", "models"), ("registry", "registry_dir"), ("host", "host"), ("port", "port")):
        if getattr(args, flag) is not None:
            overrides[name] = getattr(args, flag)
    try:
        settings = InferenceSettings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        raise CliError(f"invalid settings: {where + ': ' if where else ''}{first['msg']}") from exc
    return run(settings)


def cmd_bench_api(args: argparse.Namespace) -> int:
    from neckhead.bench.api import ApiBenchConfig, ApiBenchError, run_api_bench

    cfg = ApiBenchConfig(model=args.model, registry=args.registry, duration_s=args.duration_s,
                         max_requests=args.requests, rate=args.rate, pin=args.pin, plot=args.out.with_suffix(".png"),
                         server_log=args.out.with_suffix(".server.log"))
    try:
        result, _ = run_api_bench(cfg)
    except ApiBenchError as exc:
        raise CliError(str(exc)) from exc
    _write_atomic(args.out, json.dumps(result, indent=2, default=_json_default) + "\n")
    print(json.dumps(result["summary"], indent=2))
    for name, check in result["pass"].items():
        print(f"{name}: {'PASS' if check['pass'] else 'FAIL'} (measured {check['measured']}, target {check['target']})")
    print(f"wrote {args.out}, {cfg.plot} and {cfg.server_log}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from neckhead.demo import run_demo

    return run_demo(quick=args.quick, data_dir=args.data, run_dir=args.run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="neckhead", description=__doc__)
    parser.add_argument("--version", action="version", version=f"neckhead {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    model = sub.add_parser("model", help="inspect or export the neck-head model").add_subparsers(dest="model_cmd",
                                                                                              required=True)
    info = model.add_parser("info", help="bodies, DOFs, muscles per layer, anatomy hash")
    info.add_argument("--json", action="store_true")
    _add_model_args(info)
    info.set_defaults(func=cmd_model_info)
    export = model.add_parser("export", help="write a standalone MJCF (opens in python -m mujoco.viewer)")
    export.add_argument("out", type=Path)
    _add_model_args(export)
    export.set_defaults(func=cmd_model_export)

    solve = sub.add_parser("solve", help="IK + static optimization of one pose (angles relative to the shoulders)")
    solve.add_argument("--yaw-deg", type=_finite, required=True)
    solve.add_argument("--pitch-deg", type=_finite, required=True)
    solve.add_argument("--shoulder-pitch-deg", type=_finite, default=0.0)
    solve.add_argument("--shoulder-roll-deg", type=_finite, default=0.0)
    solve.add_argument("--solver", choices=["daqp", "osqp", "quadprog"], default="daqp")
    solve.add_argument("--hold-s", type=_finite, default=0.0, help="then simulate this long with the reflex")
    solve.add_argument("--kp", type=_finite, default=20.0)
    solve.add_argument("--kd", type=_finite, default=1.0)
    solve.add_argument("--json", action="store_true")
    _add_model_args(solve)
    solve.set_defaults(func=cmd_solve)

    bench = sub.add_parser("bench", help="benchmarks (JSON out)").add_subparsers(dest="bench_cmd", required=True)
    statics = bench.add_parser("statics", help="IK + statics speed, QP solvers, pose hold")
    statics.add_argument("--out", type=Path, required=True)
    statics.add_argument("--samples", type=int, default=20_000)
    statics.add_argument("--hold-poses", type=int, default=200)
    statics.add_argument("--head-range-deg", type=_finite, default=50.0)
    statics.add_argument("--seed", type=int, default=0)
    statics.add_argument("--tilt", action=argparse.BooleanOptionalAction, default=None,
                         help="tilt the shoulders over the paper grid (default: on for neck72, off for --mjcf)")
    statics.add_argument("--vs-opensim", action="store_true", help="also run OpenSim's Static Optimization")
    _add_model_args(statics)
    statics.set_defaults(func=cmd_bench_statics)

    datagen = sub.add_parser("datagen", help="generate a training set on the Celery farm (see also: status, resume)")
    datagen.add_argument("--grid", help="tiny, small, paper, a grid .json or inline head=A:B:S,shoulders=A:B:S,shard=K")
    datagen.add_argument("--out", help="dataset directory or fsspec URL (e.g. s3://bucket/prefix)")
    datagen.add_argument("--broker", help="redis://host:port/db (default: $NECKHEAD_BROKER_URL, else 'embedded')")
    datagen.add_argument("--workers", type=int, help="local worker processes to start (default: CPU count; 0 = "
                         "only remote workers)")
    datagen.add_argument("--json", action="store_true", help="print the report as JSON")
    datagen.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_model_args(datagen)
    datagen.set_defaults(func=cmd_datagen)
    datagen_sub = datagen.add_subparsers(dest="datagen_cmd")
    resume = datagen_sub.add_parser("resume", help="re-enqueue exactly the shards that storage lacks")
    resume.add_argument("dir")
    resume.add_argument("--broker")
    resume.add_argument("--workers", type=int)
    resume.add_argument("--json", action="store_true")
    resume.add_argument("--quiet", action="store_true")
    resume.set_defaults(func=cmd_datagen_resume)
    status = datagen_sub.add_parser("status", help="what storage holds and what the farm is doing")
    status.add_argument("dir")
    status.add_argument("--broker")
    status.add_argument("--json", action="store_true")
    status.add_argument("--verify", action="store_true", help="also check every shard's sha256")
    status.set_defaults(func=cmd_datagen_status)

    worker = sub.add_parser("worker", help="a data-farm worker: joins the broker's queue (run one per machine)")
    worker.add_argument("--broker", help="redis://host:port/db (default: $NECKHEAD_BROKER_URL, else 'embedded')")
    worker.add_argument("--concurrency", type=int, help="pool processes (default: CPU count)")
    worker.add_argument("--loglevel", default="INFO")
    worker.add_argument("--check", action="store_true", help="health check: exit 0 if this host's pool processes "
                        "heartbeat (for container healthchecks)")
    worker.set_defaults(func=cmd_worker)

    bdatagen = bench.add_parser("datagen", help="the paper grid through Celery + Redis vs the raw statics rate")
    bdatagen.add_argument("--out", type=Path, required=True)
    bdatagen.add_argument("--broker", help="redis URL (default: $NECKHEAD_BROKER_URL or redis://127.0.0.1:6379/0)")
    bdatagen.add_argument("--workers", type=int, default=2)
    bdatagen.add_argument("--grid", choices=["tiny", "small", "paper"], default="paper")
    bdatagen.add_argument("--keep", type=Path, help="keep the generated dataset in this directory")
    bdatagen.set_defaults(func=cmd_bench_datagen)

    train = sub.add_parser("train", help="train a controller network on a dataset and export ONNX + model card")
    train.add_argument("--data", type=Path, required=True, help="dataset directory written by `neckhead datagen`")
    train.add_argument("--out", type=Path, required=True, help="run directory (checkpoint, progress, model)")
    train.add_argument("--arch", choices=["sda", "shallow", "mlp", "state"], default="sda")
    train.add_argument("--preset", choices=["paper", "fast"], default="fast")
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    train.add_argument("--time-cap-min", type=_finite, help="stop training after this long, then evaluate/export")
    train.add_argument("--pairs-per-epoch", type=int)
    train.add_argument("--pretrain-epochs-per-layer", type=int)
    train.add_argument("--finetune-max-epochs", type=int)
    train.add_argument("--batch-size", type=int)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: one per core)")
    train.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    train.add_argument("--no-verify", action="store_true", help="skip the dataset's sha256 check")
    train.add_argument("--register", type=Path, help="also add the model to this registry directory")
    train.add_argument("--name", help="registry name (default: ARCH-PRESET)")
    train.add_argument("--quiet", action="store_true")
    train.add_argument("--aggregate", type=int, default=0, metavar="N",
                       help="then N rounds of closed-loop aggregation (DAgger): roll out, label, fine-tune")
    train.add_argument("--aggregate-scenarios", type=int, default=8, help="random scenarios per aggregation round")
    train.add_argument("--aggregate-duration-s", type=_finite, default=12.0, help="length of each of them")
    _add_model_args(train)
    train.set_defaults(func=cmd_train)

    evaluate = sub.add_parser("eval", help="run a controller on a scenario in the closed loop: metrics JSON + plot")
    evaluate.add_argument("--controller", required=True,
                          help="oracle, reflex, a model directory or model.onnx, or http://HOST:PORT/MODEL[@vN]")
    evaluate.add_argument("--scenario", required=True, help="a scenario .json or a library name")
    evaluate.add_argument("--out", type=Path, required=True, help="metrics JSON")
    evaluate.add_argument("--plot", type=Path, help="plot PNG (default: beside --out)")
    evaluate.add_argument("--setpoint", choices=["sensed", "level"],
                          help="reflex setpoint frame (default: level for the shallow baseline, else sensed)")
    _add_loop_args(evaluate)
    _add_model_args(evaluate)
    evaluate.set_defaults(func=cmd_eval)

    bsim = bench.add_parser("sim", help="every scenario x every controller in the closed loop (table + plots)")
    bsim.add_argument("--out", type=Path, required=True)
    bsim.add_argument("--sda", type=Path, help="SdA run directory (its aggregated/ model is used too)")
    bsim.add_argument("--state", type=Path, help="proprioceptive-input run directory")
    bsim.add_argument("--shallow", type=Path, help="shallow-baseline run directory")
    bsim.add_argument("--scenario", action="append", help="only these scenarios (repeatable; default: the library)")
    bsim.add_argument("--workers", type=int, default=2)
    bsim.add_argument("--dt2ms", action=argparse.BooleanOptionalAction, default=True,
                      help="also run the aggregated SdA at 2 ms physics steps")
    _add_loop_args(bsim)
    bsim.set_defaults(func=cmd_bench_sim)

    btrain = bench.add_parser("train", help="paper Fig. 4 (depth x pretraining) and a model's static accuracy")
    btrain.add_argument("--data", type=Path, required=True)
    btrain.add_argument("--out", type=Path, required=True)
    btrain.add_argument("--model", type=Path, help="a run or model directory (model.onnx + model.json) to check")
    btrain.add_argument("--pairs", type=int, default=500, help="test pairs for the static accuracy")
    btrain.add_argument("--fig4", action=argparse.BooleanOptionalAction, default=True)
    btrain.add_argument("--paper-timing", action=argparse.BooleanOptionalAction, default=True,
                        help="time the paper preset per layer and project its full schedule")
    btrain.add_argument("--pairs-per-epoch", type=int, default=100_000)
    btrain.add_argument("--epochs", type=int, default=8)
    btrain.set_defaults(func=cmd_bench_train)

    serve = sub.add_parser("serve", help="the inference API: OIP v2 + /v1/activations over FastAPI + ONNX Runtime")
    serve.add_argument("--model", action="append", metavar="PATH_OR_NAME",
                       help="registry NAME (its promoted version, else the newest), NAME@vN, NAME:latest, or a path to "
                       "a model directory or model.onnx; repeat to serve several side by side (default: "
                       "$NECKHEAD_MODELS)")
    serve.add_argument("--registry", type=Path, help="model registry directory (default: $NECKHEAD_REGISTRY_DIR, "
                       "else out/registry)")
    serve.add_argument("--host", help="listen address (default: $NECKHEAD_HOST, else 127.0.0.1)")
    serve.add_argument("--port", type=int, help="listen port (default: $NECKHEAD_PORT, else 8000)")
    serve.set_defaults(func=cmd_serve)

    bapi = bench.add_parser("api", help="the inference API under load (real uvicorn on loopback) vs raw ONNX Runtime")
    bapi.add_argument("--out", type=Path, required=True)
    bapi.add_argument("--model", required=True, help="registry reference or model path (as for `serve --model`)")
    bapi.add_argument("--registry", type=Path, help="model registry directory (default: out/registry)")
    bapi.add_argument("--duration-s", type=_finite, default=5.0, help="length of each measured phase")
    bapi.add_argument("--requests", type=int, default=50_000, help="cap on the requests of each phase")
    bapi.add_argument("--rate", type=_finite, default=500.0, help="open-loop rate of the batch-1 latency phase")
    bapi.add_argument("--pin", action=argparse.BooleanOptionalAction, default=True,
                      help="server on core 0, load generator on core 1")
    bapi.set_defaults(func=cmd_bench_api)

    demo = sub.add_parser("demo", help="solve and hold a sweep of poses and print a report")
    demo.add_argument("--quick", action="store_true", help="coarser sweep and the tiny grid")
    demo.add_argument("--data", type=Path, default=Path("out") / "demo-data", help="where the farm writes the dataset")
    demo.add_argument("--run", type=Path, default=Path("out") / "demo-run", help="where the demo model is trained")
    demo.set_defaults(func=cmd_demo)
    return parser


def args_need_trainer(argv: Sequence[str] | None) -> bool:
    words = list(sys.argv[1:] if argv is None else argv)
    return bool(words) and words[0] == "train"


def args_serve_inference(argv: Sequence[str] | None) -> bool:
    """`serve` and `bench api` run in an inference-only install: no MuJoCo, no torch imported for them."""
    words = list(sys.argv[1:] if argv is None else argv)
    return words[:1] == ["serve"] or words[:2] == ["bench", "api"]


def main(argv: Sequence[str] | None = None) -> int:
    errors: tuple[type[BaseException], ...] = (CliError, ValueError, OSError)
    if args_serve_inference(argv):
        from neckhead.inference.models import ModelLoadError
        from neckhead.modelcard.registry import RegistryError

        errors = (*errors, ModelLoadError, RegistryError)
    else:
        from neckhead.biomech.anatomy import AnatomyError
        from neckhead.biomech.ik import PoseRangeError
        from neckhead.biomech.model import ModelError
        from neckhead.datagen.core import DatagenError

        errors = (*errors, ModelError, PoseRangeError, AnatomyError, DatagenError)
    if args_need_trainer(argv):
        from neckhead.modelcard.card import ModelCardError
        from neckhead.trainer.export import ExportError
        from neckhead.trainer.loop import TrainingError

        errors = (*errors, TrainingError, ExportError, ModelCardError)

    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except KeyboardInterrupt:
        print("neckhead: interrupted; committed work is kept (datagen: `neckhead datagen resume DIR`)", file=sys.stderr)
        return 130
    except errors as exc:
        print(f"neckhead: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
