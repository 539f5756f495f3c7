"""`neckhead bench statics | datagen | train | sim | api`: benchmarks writing JSON (+ plots); flags checked first."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from neckhead.cli.common import (
    CliError,
    _check_model_args,
    _model,
    check_dataset,
    check_model_dir,
    check_out_dir,
    check_out_file,
    is_nonempty_dir,
    write_json,
)
from neckhead.cli.datagen import _datagen_settings
from neckhead.cli.eval import _loop_settings

DEFAULT_BENCH_BROKER = "redis://127.0.0.1:6379/0"
MAX_HEAD_RANGE_DEG = 90.0


def cmd_bench_statics(args: argparse.Namespace) -> int:
    from neckhead.bench.statics import StaticsBenchConfig, run_statics_bench

    check_out_file(args.out, "--out")
    if not 0.0 < args.head_range_deg <= MAX_HEAD_RANGE_DEG:
        raise CliError(f"--head-range-deg must be in (0, {MAX_HEAD_RANGE_DEG:g}], got {args.head_range_deg:g}")
    _check_model_args(args)
    model = _model(args)
    if args.vs_opensim:
        from neckhead.bench.opensim_peer import INSTALL_HINT, MIN_FRAMES, opensim_available

        if args.opensim_frames <= MIN_FRAMES:
            raise CliError(f"--opensim-frames must exceed {MIN_FRAMES} (the short run of the marginal timing)")

        if not opensim_available():
            raise CliError(f"--vs-opensim needs OpenSim: {INSTALL_HINT}")
        if model.name != "neck6d":
            raise CliError(
                "--vs-opensim compares on neck6d: pass --mjcf .../neck6d.xml --head-body skull --base-body spine"
            )
    tilt = args.mjcf is None if args.tilt is None else args.tilt
    cfg = StaticsBenchConfig(
        samples=args.samples,
        hold_poses=args.hold_poses,
        tilt_shoulders=tilt,
        head_range_deg=args.head_range_deg,
        seed=args.seed,
        vs_opensim=args.vs_opensim,
        opensim_frames=args.opensim_frames,
        plot=args.out.with_suffix(".png"),
    )
    result = run_statics_bench(model, cfg)
    _write_summarized(args.out, result)
    print(f"wrote {args.out}")
    return 0


def _check_keep(keep: Path) -> None:
    """--keep is emptied first: only a directory that is new, empty or an earlier bench's dataset."""
    from neckhead.data.manifest import MANIFEST

    check_out_dir(keep, "--keep")
    if is_nonempty_dir(keep) and not (keep / MANIFEST).is_file():
        raise CliError(f"--keep: {keep} is not empty and not a neckhead dataset; the bench would delete it")


def cmd_bench_datagen(args: argparse.Namespace) -> int:
    from urllib.parse import urlsplit

    check_out_file(args.out, "--out")
    broker = args.broker or _datagen_settings(argparse.Namespace()).broker_url or DEFAULT_BENCH_BROKER
    from neckhead.bench.datagen import DatagenBenchConfig, run_datagen_bench

    if urlsplit(broker).scheme not in ("redis", "rediss"):
        raise CliError(
            f"--broker: the datagen bench measures Celery on Redis: need redis://HOST:PORT/DB, got {broker!r}"
        )
    if args.keep is not None:
        _check_keep(args.keep)
    cfg = DatagenBenchConfig(
        broker_url=broker, workers=args.workers, grid=args.grid, keep_dir=args.keep, plot=args.out.with_suffix(".png")
    )
    result = run_datagen_bench(cfg)
    _write_summarized(args.out, result)
    print(f"wrote {args.out}")
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    check_out_file(args.out, "--out")
    check_dataset(args.data, "--data")
    if args.model is not None:
        check_model_dir(args.model, "--model")
    if args.model is None and not args.fig4 and not args.paper_timing:
        raise CliError("nothing to measure: pass --model, or leave --fig4 or --paper-timing on")
    result: dict[str, Any] = {"data": str(args.data)}
    if args.model is not None:
        result.update(_static_accuracy(args.model, str(args.data), args.pairs))
    if args.paper_timing:
        result["paper_preset_timing"] = _paper_timing(str(args.data))
    if args.fig4:
        result["fig4"] = _fig4(str(args.data), args.pairs_per_epoch, args.epochs, args.out.with_suffix(".png"))
    from neckhead.bench.train import acceptance

    result["acceptance"] = acceptance(result)
    write_json(args.out, result)
    _print_checks(result["acceptance"])
    print(f"wrote {args.out}")
    return 0


def _static_accuracy(model: Path, data: str, pairs: int) -> dict[str, Any]:
    from neckhead.bench.train import StaticAccuracyConfig, static_accuracy

    print(f"static accuracy of {model} on {pairs} test pairs ...")
    sa = static_accuracy(model, data, StaticAccuracyConfig(pairs=pairs))
    print(
        f"  network: median {sa['network']['median_deg']:.3f}°, p95 {sa['network']['p95_deg']:.3f}°; "
        f"oracle median {sa['oracle']['median_deg']:.3f}°"
    )
    metrics_file = model / "metrics.json"
    return {
        "static_accuracy": sa,
        "model_metrics": json.loads(metrics_file.read_text()) if metrics_file.is_file() else {},
    }


def _paper_timing(data: str) -> dict[str, Any]:
    from neckhead.bench.train import paper_preset_timing

    print("timing the paper preset (SGD, batch 32, one thread) per layer ...")
    timing = paper_preset_timing(data)
    print(f"  pretraining projected to {timing['pretraining_projected_h']:.1f} h")
    return timing


def _fig4(data: str, pairs_per_epoch: int, epochs: int, plot: Path) -> Any:
    from neckhead.bench.plots import plot_fig4
    from neckhead.bench.train import Fig4Config, fig4_curves

    cfg = Fig4Config(pairs_per_epoch=pairs_per_epoch, finetune_epochs=epochs)
    print(
        f"Fig. 4: depths {cfg.depths}, with/without pretraining, {cfg.finetune_epochs} epochs of "
        f"{cfg.pairs_per_epoch:,} pairs ..."
    )
    with tempfile.TemporaryDirectory(prefix="neckhead-fig4-") as work:
        curves = fig4_curves(data, cfg, Path(work))
    plot_fig4(curves, plot)
    return curves


def _check_bench_sim(args: argparse.Namespace) -> None:
    """Every controller loads and fits the model, every scenario parses, before the worker pool starts."""
    from neckhead.bench.sim import controller_specs
    from neckhead.control.controllers import build_controller
    from neckhead.simulation.scenario import load_scenario

    check_out_file(args.out, "--out")
    _check_model_args(args)
    for flag, run in (("--sda", args.sda), ("--state", args.state), ("--shallow", args.shallow)):
        if run is not None:
            check_model_dir(run, flag)
    for ref in args.scenario or []:
        load_scenario(ref)
    model = _model(args)
    for _label, spec in controller_specs(args.sda, args.state, args.shallow):
        build_controller(spec, model)
    if args.dt2ms:
        _loop_settings(args, physics_dt_s=0.002)


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from neckhead.bench.sim import run_bench

    loop = _loop_settings(args)
    _check_bench_sim(args)
    report = run_bench(
        args.out,
        sda=args.sda,
        state=args.state,
        shallow=args.shallow,
        scenario_refs=args.scenario,
        workers=args.workers,
        dt2ms=args.dt2ms,
        loop=loop,
        model_args=(args.mjcf, args.head_body, args.base_body),
    )
    _write_measured(args.out, report, report["wall_s"])
    return 0


def cmd_bench_api(args: argparse.Namespace) -> int:
    from neckhead.bench.api import ApiBenchConfig, run_api_bench
    from neckhead.modelcard.registry import Registry

    check_out_file(args.out, "--out")
    Registry(args.registry or Path("out/registry")).resolve(args.model, promoted=True)
    cfg = ApiBenchConfig(
        model=args.model,
        registry=args.registry,
        duration_s=args.duration_s,
        max_requests=args.requests,
        rate=args.rate,
        pin=args.pin,
        plot=args.out.with_suffix(".png"),
        server_log=args.out.with_suffix(".server.log"),
        repeat=args.repeat,
    )
    result, _ = run_api_bench(cfg)
    _write_summarized(args.out, result)
    _print_checks(result["pass"])
    print(f"wrote {args.out}, {cfg.plot} and {cfg.server_log}")
    return 0


def _write_summarized(out: Path, result: dict[str, Any]) -> None:
    """The JSON, then its summary on stdout."""
    write_json(out, result)
    print(json.dumps(result["summary"], indent=2))


def _write_measured(out: Path, result: dict[str, Any], wall_s: float) -> None:
    """The JSON (no NaN), the bench's table if it made one, every acceptance check, and where it all went."""
    write_json(out, result, allow_nan=False)
    if "table_markdown" in result:
        print(result["table_markdown"])
    _print_checks(result["acceptance"])
    print(f"wrote {out} and {result['plot']} ({wall_s:.0f} s)")


def _print_checks(checks: dict[str, Any]) -> None:
    """One line per acceptance check: PASS, FAIL or NOT MEASURED (never a pass), then the verdict if there is one."""
    for name, check in checks.items():
        if isinstance(check, dict) and "status" in check:
            figures = ", ".join(f"{k} {v}" for k, v in check.items() if k in ("measured", "median", "target"))
            print(f"{name}: {str(check['status']).upper()}" + (f" ({figures})" if figures else ""))
    if isinstance(checks.get("verdict"), str):
        print(f"verdict: {checks['verdict'].upper()}")


def cmd_bench_stream(args: argparse.Namespace) -> int:
    from neckhead.bench.stream import run_stream_bench

    check_out_file(args.out, "--out")
    if args.model is not None:
        check_model_dir(args.model, "--model")
    report = run_stream_bench(args.out, duration_s=args.duration_s, model_dir=args.model)
    _print_checks(report["acceptance"])
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


def cmd_bench_console(args: argparse.Namespace) -> int:
    from neckhead.bench.console import run_console_bench

    check_out_file(args.out, "--out")
    if args.data is not None:
        check_dataset(args.data, "--data")
    report = run_console_bench(
        args.out,
        events=args.events,
        rate_hz=args.rate,
        latency_events=args.latency_events,
        train_repeats=args.train_repeats,
        data=args.data,
        listing_repeats=args.listing_repeats,
    )
    _print_checks(report["acceptance"])
    print(f"wrote {args.out}")
    return 0


def cmd_bench_tone(args: argparse.Namespace) -> int:
    """The push test at tone 0 / 0.5 / 1 (issue 16 §2): every controller and scenario checked before any push."""
    from neckhead.bench.tone import ToneBenchConfig, run_tone_bench
    from neckhead.control.controllers import build_controller

    check_out_file(args.out, "--out")
    _check_model_args(args)
    loop = _loop_settings(args)
    controllers = [("oracle", "oracle"), *((_short_label(spec), spec) for spec in args.controller or [])]
    try:
        cfg = ToneBenchConfig(
            impulse_ns=args.impulse_ns,
            push_s=args.push_ms / 1e3,
            controllers=tuple(controllers),
            loop=loop,
            plot=args.out.with_suffix(".png"),
        )
    except ValueError as exc:
        raise CliError(f"bench tone: {exc}") from exc
    model = _model(args)
    for _label, spec in controllers:
        build_controller(spec, model)
    print(
        f"bench tone: {cfg.impulse_ns:g} N·s pushes in {args.push_ms:g} ms on the skull of {model.name}, "
        f"tones {', '.join(f'{t:g}' for t in cfg.tones)}, {len(controllers)} controller(s) ..."
    )
    result = run_tone_bench(model, cfg)
    _write_measured(args.out, result, result["wall_s"])
    return 0


def cmd_bench_base(args: argparse.Namespace) -> int:
    """Three ways to drive the shoulder base, measured on the wagon paths (issue 15 §1); nothing trained."""
    from neckhead.bench.base_drive import run_base_drive_bench

    check_out_file(args.out, "--out")
    t0 = time.perf_counter()
    result = run_base_drive_bench(args.out, duration_s=args.seconds, repeats=args.repeats)
    _write_measured(args.out, result, time.perf_counter() - t0)
    return 0


def cmd_bench_eyes(args: argparse.Namespace) -> int:
    """The oculomotor model against the literature and gaze error in the loop (issue 15 §2); nothing trained."""
    from neckhead.bench.eyes import run_eyes_bench
    from neckhead.biomech.model import builtin_model

    check_out_file(args.out, "--out")
    loop = _loop_settings(args)
    print("bench eyes: main sequence, pursuit, gaze error with the oracle on pursuit_10/20/40, gaze_steps_40 ...")
    result = run_eyes_bench(args.out, builtin_model(), loop)
    _write_measured(args.out, result, result["wall_s"])
    return 0


def _short_label(spec: str) -> str:
    """A network's label in the tone table: its run directory's name (the model name of an API URL)."""
    if spec.startswith(("http://", "https://")):
        return spec.rstrip("/").rpartition("/")[2]
    path = Path(spec)
    if path.name == "model.onnx":
        path = path.parent
    return f"{path.parent.name}/{path.name}" if path.name == "aggregated" else path.name
