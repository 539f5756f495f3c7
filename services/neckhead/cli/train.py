"""`neckhead train`: every flag checked (run dir, dataset, registry name and directory) before training starts.

In process by default; `--submit` sends the same checked config to the train queue and follows its events
(`neckhead train follow RUN_ID`, `neckhead train cancel RUN_ID`); `neckhead worker --queue train` runs it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neckhead.cli.common import (
    CliError,
    _check_model_args,
    _model,
    check_dataset,
    check_out_dir,
    is_nonempty_dir,
    settings_checked,
)

if TYPE_CHECKING:
    from neckhead.trainer.config import TrainConfig
    from neckhead.trainer_service.runs import Runs
    from neckhead.trainer_service.settings import TrainServiceSettings


def _check_registry(location: Path | str) -> None:
    """--register: a writable directory, or a registry URL whose store answers (bucket, credentials) now."""
    if isinstance(location, Path):
        check_out_dir(location, "--register")
        return
    from neckhead.modelcard.registry import Registry, RegistryError

    try:
        Registry(location).check()
    except RegistryError as exc:
        raise CliError(f"--register: {exc}") from exc


def _registry_ref(location: Path | str | None) -> str | None:
    """The registry as the train queue's worker sees it: an absolute directory or the URL as given."""
    if location is None:
        return None
    return str(location.resolve()) if isinstance(location, Path) else location


SUBMIT_EPILOG = """\
the train queue:
  neckhead worker --queue train [--broker URL]          run submitted runs (torch; one at a time)
  neckhead train --data D --out RUN ... --submit        send this run (RUN on shared storage; its name is the run id)
                                                        and follow it; Ctrl-C detaches, the run goes on
  neckhead train follow RUN_ID                          follow a submitted run again
  neckhead train cancel RUN_ID                          stop it at its next checkpoint (status: cancelled)
  neckhead train --data D --out RUN ... --submit --resume    continue a cancelled or failed run from its checkpoint
  neckhead train ... --submit --aggregate N             train, then N DAgger rounds in the same run (each round a
                                                        checkpoint); on a trained run with --resume: only the rounds
"""


def _config(args: argparse.Namespace) -> TrainConfig:
    from neckhead.trainer.config import preset_config

    overrides: dict[str, Any] = {"seed": args.seed, "threads": args.threads, "device": args.device}
    for name in ("pairs_per_epoch", "pretrain_epochs_per_layer", "finetune_max_epochs", "batch_size"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    if args.time_cap_min is not None:
        overrides["time_cap_s"] = 60.0 * args.time_cap_min
    return preset_config(args.arch, args.preset, **overrides)


def _finished(args: argparse.Namespace) -> bool:
    """A finished run that --resume --aggregate N only aggregates."""
    return bool(args.resume and args.aggregate and (args.out / "model.json").is_file())


VOLATILE = ("time_cap_s", "threads", "device")
"""Config fields a resumed run may change (as the trainer's checkpoint identity)."""


def _check_resume(run_dir: Path, cfg: TrainConfig, dataset_id: object) -> None:
    """--resume: the run's recorded config and dataset agree with this command's (as the checkpoint will check)."""
    recorded_file = run_dir / "config.json"
    if not recorded_file.is_file():
        return
    try:
        recorded = json.loads(recorded_file.read_text())
    except (OSError, ValueError) as exc:
        raise CliError(f"--resume: unreadable {recorded_file}: {exc}") from exc
    if not isinstance(recorded, dict) or not isinstance(recorded.get("config"), dict):
        raise CliError(f"--resume: {recorded_file} is not a run's config")
    ours, theirs = cfg.to_dict(), recorded["config"]
    diff = [k for k in ours if k not in VOLATILE and theirs.get(k) != ours[k]]
    if recorded.get("dataset_id") not in (None, dataset_id):
        diff.append(f"dataset (the run's is job {recorded['dataset_id']})")
    if diff:
        raise CliError(
            f"--resume: {run_dir} was started with other settings (differs in: {', '.join(diff)}); "
            "use the same flags or another --out"
        )


def _check(args: argparse.Namespace) -> TrainConfig:
    cfg = _config(args)
    out: Path = args.out
    if args.resume:
        if not out.is_dir() or not any(out.iterdir()):
            raise CliError(f"--resume: {out} does not exist or is empty")
        if not _finished(args) and not (out / "checkpoint.pt").is_file():
            raise CliError(f"--resume: {out} has no checkpoint.pt")
    elif is_nonempty_dir(out):
        raise CliError(f"--out: {out} already holds a run; pass --resume to continue it or choose another --out")
    check_out_dir(out, "--out")
    manifest = check_dataset(args.data, "--data")
    if args.resume and not _finished(args):
        _check_resume(out, cfg, manifest.get("job_id"))
    if args.register is not None:
        from neckhead.modelcard.registry import check_name

        check_name(args.name or f"{cfg.arch}-{cfg.preset}")
        _check_registry(args.register)
    elif args.name is not None:
        raise CliError("--name is the registry name: it needs --register DIR")
    if args.aggregate:
        _check_model_args(args)
        _aggregate_fields(args)
    return cfg


def _aggregate_fields(args: argparse.Namespace, model: Any | None = None) -> dict[str, Any]:
    """--aggregate N and its flags as the train queue's request carries them (checked: CliError names the flag);
    with the model, the rollouts fitted to it and to the dataset (`_fitted_rollouts`) as the in-process run has."""
    from neckhead.trainer_service.spec import RunSpecError, check_aggregate

    fields: dict[str, Any] = {
        "rounds": args.aggregate,
        "scenarios_per_round": args.aggregate_scenarios,
        "scenario_duration_s": args.aggregate_duration_s,
        "seed": args.seed,
        "wagon": args.aggregate_wagon,
        "edge_tilts": args.aggregate_edge_tilts,
        "tones": list(args.aggregate_tones),
        "pushes_per_scenario": args.aggregate_pushes,
        "push_forward_share": args.aggregate_push_forward,
        "push_state_weight": args.aggregate_push_weight,
        "static_fraction": args.aggregate_static_fraction,
        "epochs": args.aggregate_epochs,
    }
    if model is not None:
        fitted = _fitted_rollouts(args, model)
        fields["max_tilt_deg"] = fitted["max_tilt_deg"]
        fields["range_factor"] = fitted["range_factor"]
    if args.mjcf is not None:
        fields["model"] = {"mjcf": str(args.mjcf.resolve()), "head_body": args.head_body, "base_body": args.base_body}
    try:
        checked = check_aggregate(fields)
    except RunSpecError as exc:
        field = exc.field.split(".")[1] if exc.field.count(".") else exc.field
        raise CliError(f"{AGGREGATE_FLAGS.get(field, exc.field)}: {str(exc).split(': ', 1)[-1]}") from exc
    from neckhead.control.aggregate import AggregateSettings

    try:  # the checks across fields (pushes that fit the duration), before any training
        AggregateSettings(**{k: v for k, v in checked.items() if k != "model"})
    except ValueError as exc:
        flag = "--aggregate-pushes" if "pushes" in str(exc) else "--aggregate"
        raise CliError(f"{flag}: {exc}") from exc
    return checked


AGGREGATE_FLAGS = {
    "rounds": "--aggregate",
    "scenarios_per_round": "--aggregate-scenarios",
    "scenario_duration_s": "--aggregate-duration-s",
    "tones": "--aggregate-tones",
    "pushes_per_scenario": "--aggregate-pushes",
    "push_forward_share": "--aggregate-push-forward",
    "push_state_weight": "--aggregate-push-weight",
    "static_fraction": "--aggregate-static-fraction",
    "epochs": "--aggregate-epochs",
}
"""The train flag of each aggregate request field (its error names the flag)."""


def cmd_train(args: argparse.Namespace) -> int:
    if args.data is None or args.out is None:
        raise CliError("train needs --data and --out (or a subcommand: follow RUN_ID, cancel RUN_ID)")
    if not args.submit and (args.detach or args.broker):
        raise CliError("--detach and --broker go with --submit")
    if args.submit:
        return _submit(args)
    cfg = _check(args)
    model = _model(args) if args.aggregate else None  # loaded (and checked) before hours of training
    summary = _finished_summary(args) if _finished(args) else _train(args, cfg)
    model_dir = args.out
    if model is not None:
        model_dir = _aggregate(args, model, summary)
    if args.register is not None:
        from neckhead.modelcard.registry import Registry

        version = Registry(args.register).register(model_dir, args.name or f"{cfg.arch}-{cfg.preset}")
        summary["registered"] = f"{version.name}@v{version.version}"
    print(json.dumps(summary, indent=2))
    return 0


def _finished_summary(args: argparse.Namespace) -> dict[str, Any]:
    from neckhead.modelcard.card import read_card

    card = read_card(args.out / "model.json")
    return {
        "run": str(args.out),
        "arch": card["arch"],
        "preset": card["preset"],
        "test_rmse": card["metrics"].get("test_rmse"),
        "trained": "earlier",
        "onnx_sha256": card["onnx"]["sha256"],
    }


def _train(args: argparse.Namespace, cfg: TrainConfig) -> dict[str, Any]:
    from neckhead.trainer.run import train_run

    result = train_run(
        str(args.data), args.out, cfg, resume=args.resume, progress=not args.quiet, verify_data=not args.no_verify
    )
    m = result.metrics
    return {
        "run": str(result.run_dir),
        "arch": cfg.arch,
        "preset": cfg.preset,
        "wall_s": round(result.wall_s, 1),
        "test_rmse": m["test_rmse"],
        "test_rmse_level_shoulders": m["test_rmse_level_shoulders"],
        "test_rmse_tilted_shoulders": m["test_rmse_tilted_shoulders"],
        "time_capped": m["time_capped"],
        "epochs": m["epochs"],
        "onnx_sha256": result.card["onnx"]["sha256"],
    }


def _fitted_rollouts(args: argparse.Namespace, model: Any) -> dict[str, Any]:
    """The rollouts fitted to the model and the dataset: the model's declared range (its loop clamp and scenario
    factor, `biomech.registry.ModelRange`) and the dataset grid's shoulder range (the `wide` grid: ±35°)."""
    from neckhead.biomech.registry import model_range
    from neckhead.simulation.loop import LoopSettings
    from neckhead.simulation.scenario import MAX_SHOULDER_DEG

    fit = model_range(model)
    grid = check_dataset(args.data, "--data")["grid"]
    tilt = max(abs(grid[a][k]) for a in ("shoulder_pitch", "shoulder_roll") for k in ("start_deg", "stop_deg"))
    return {
        "max_tilt_deg": min(MAX_SHOULDER_DEG, tilt / fit.scenario_factor),
        "range_factor": fit.scenario_factor,
        "loop": LoopSettings(head_range_deg=fit.head_deg),
    }


def _aggregate(args: argparse.Namespace, model: Any, summary: dict[str, Any]) -> Path:
    from neckhead.control.aggregate import AggregateSettings, aggregate

    fields = {k: v for k, v in _aggregate_fields(args, model).items() if k != "model"}  # as --submit sends them
    settings = AggregateSettings(**fields, loop=_fitted_rollouts(args, model)["loop"])
    agg = aggregate(args.out, str(args.data), model, settings, resume=bool(args.resume))  # as the train queue does
    summary["aggregated"] = {
        "model": str(agg.final_dir),
        "rounds": len(agg.rounds),
        "wall_s": round(agg.wall_s, 1),
        "states": agg.rounds[-1]["total_states"],
        "rollout_head_error_rms_deg_by_round": [r["rollout_head_error_rms_deg_mean"] for r in agg.rounds],
    }
    return Path(agg.final_dir)


# --- the train queue ------------------------------------------------------------------------------------------------


def _service_settings(args: argparse.Namespace) -> TrainServiceSettings:
    from neckhead.trainer_service.settings import TrainServiceSettings

    overrides: dict[str, Any] = {}
    if getattr(args, "broker", None):
        overrides["broker_url"] = None if args.broker == "embedded" else args.broker
    with settings_checked():
        return TrainServiceSettings(**overrides)


def _store(settings: TrainServiceSettings) -> Runs:
    from neckhead.trainer_service.submit import SubmitError, check_broker

    try:
        return check_broker(settings)
    except SubmitError as exc:
        raise CliError(str(exc)) from exc


def _submit(args: argparse.Namespace) -> int:
    from neckhead.trainer_service.spec import RunRequest, check_run_id
    from neckhead.trainer_service.submit import SubmitError, submit_run

    cfg = _check(args)
    check_run_id(args.out.name, "--out")
    settings = _service_settings(args)
    store = _store(settings)
    data = str(args.data) if "://" in str(args.data) else str(Path(args.data).resolve())
    request = RunRequest(
        run_dir=str(args.out.resolve()),
        data=data,
        config=cfg.to_dict(),
        verify_data=not args.no_verify,
        register_dir=_registry_ref(args.register),
        register_name=(args.name or f"{cfg.arch}-{cfg.preset}") if args.register else None,
        aggregate=_aggregate_fields(args, _model(args)) if args.aggregate else None,
    )
    try:
        record = submit_run(settings, request, store)
    except SubmitError as exc:
        raise CliError(str(exc)) from exc
    run_id = record["id"]
    print(
        f"submitted run {run_id} to the train queue ({settings.describe_broker()}): {request.run_dir}", file=sys.stderr
    )
    if args.detach:
        print(json.dumps({"run": run_id, "status": record["status"], "run_dir": request.run_dir}))
        return 0
    return _follow(store, run_id, Path(request.run_dir), cfg.to_dict(), quiet=args.quiet)


def _lookup(store: Runs, run_id: str) -> dict[str, Any]:
    from neckhead.trainer_service.spec import RunSpecError, check_run_id

    try:
        check_run_id(run_id, "RUN_ID")
    except RunSpecError as exc:
        raise CliError(str(exc)) from exc
    record = store.get(run_id)
    if record is None:
        raise CliError(f"RUN_ID: no run {run_id!r} is known to the broker at {store.describe()}")
    return record


def cmd_train_follow(args: argparse.Namespace) -> int:
    store = _store(_service_settings(args))
    record = _lookup(store, args.run_id)
    return _follow(store, args.run_id, Path(record["run_dir"]), record.get("config") or {}, quiet=args.quiet)


def cmd_train_cancel(args: argparse.Namespace) -> int:
    from neckhead.trainer_service.submit import SubmitError, cancel_run

    settings = _service_settings(args)
    store = _store(settings)
    _lookup(store, args.run_id)
    try:
        record = cancel_run(settings, args.run_id, store)
    except SubmitError as exc:
        raise CliError(str(exc)) from exc
    print(
        f"run {args.run_id}: {record['status']}; it stops at its next checkpoint (status cancelled); continue it "
        "with the same `neckhead train ... --submit --resume`",
        file=sys.stderr,
    )
    print(json.dumps({"run": args.run_id, "status": record["status"], "cancel_requested": True}))
    return 0


def _epochs_total(config: dict[str, Any]) -> int | None:
    try:
        pretrain = len(config["hidden"]) * int(config["pretrain_epochs_per_layer"]) if config.get("pretrain") else 0
        return pretrain + int(config["finetune_max_epochs"])
    except (KeyError, TypeError, ValueError):
        return None


def _follow(store: Runs, run_id: str, run_dir: Path, config: dict[str, Any], quiet: bool = False) -> int:
    """The run's events as a progress bar (an epoch a step, at most: early stopping ends it sooner) until it ends;
    then its final record. Ctrl-C detaches: the run goes on."""
    from tqdm import tqdm

    from neckhead.trainer_service.runs import FINAL
    from neckhead.trainer_service.submit import follow_events

    bar = tqdm(
        total=_epochs_total(config),
        unit="epoch",
        desc=f"run {run_id}",
        disable=quiet,
        mininterval=0.2,
        dynamic_ncols=True,
    )
    record: dict[str, Any] | None = None
    last_poll, broker_warned, ended_by_event = 0.0, False, None
    try:
        for event in follow_events(run_dir):
            kind = event.get("event")
            if kind == "epoch":
                bar.update(1)
                bar.set_description(f"run {run_id} ({event.get('phase')})", refresh=False)
                val = event.get("val_mse")
                eta = event.get("eta_s")
                bar.set_postfix_str(
                    f"{event.get('phase')} layer {event.get('layer', '-')} loss "
                    f"{float(event.get('loss', math.nan)):.5f}"
                    + (f" val {float(val):.5f}" if val is not None else "")
                    + f" {int(event.get('samples_per_s', 0)):,} samples/s"
                    + (f" eta<={float(eta):.0f}s" if eta is not None else "")
                )
            elif kind == "aggregate_round":
                bar.write(_round_line(run_id, event))
            elif kind in ("exported", "cancelled", "aggregated"):
                ended_by_event = kind
            now = time.monotonic()
            if now - last_poll > 0.5 or (ended_by_event and not event):
                last_poll = now
                try:
                    record = store.get(run_id)
                    broker_warned = False
                except Exception as exc:  # the broker went away: the events still come from shared storage
                    if not broker_warned:
                        bar.write(f"broker unreachable ({type(exc).__name__}); following {run_dir} meanwhile")
                        broker_warned = True
                    if ended_by_event:
                        break
                    continue
                if record is not None and record.get("status") in FINAL and not event:
                    break
    except KeyboardInterrupt:
        bar.close()
        print(
            f"detached: run {run_id} goes on in the train queue. Follow it: `neckhead train follow {run_id}`; "
            f"cancel it: `neckhead train cancel {run_id}`",
            file=sys.stderr,
        )
        return 0
    finally:
        bar.close()
    summary = _run_summary(run_id, run_dir, record)
    print(json.dumps(summary, indent=2))
    return 0 if summary["status"] in ("done", "cancelled") else 1


def _round_line(run_id: str, event: dict[str, Any]) -> str:
    def num(key: str, spec: str) -> str:
        value = event.get(key)
        return "n/a" if value is None else format(float(value), spec)

    eta = event.get("eta_s")
    return (
        f"run {run_id} aggregate round {event.get('round')}/{event.get('rounds')}"
        + (" (reloaded)" if event.get("reloaded") else "")
        + f": {event.get('new_states')} new states ({event.get('total_states')} in all), rollout head error RMS "
        f"{num('rollout_head_error_rms_deg', '.2f')} deg, held-out states MSE {num('heldout_states_mse', '.2e')}"
        + (f", eta<={float(eta):.0f}s" if eta is not None else "")
    )


def _run_summary(run_id: str, run_dir: Path, record: dict[str, Any] | None) -> dict[str, Any]:
    status = (record or {}).get("status") or ("done" if (run_dir / "model.json").is_file() else "unknown")
    out: dict[str, Any] = {"run": run_id, "run_dir": str(run_dir), "status": status}
    metrics_file = run_dir / "metrics.json"
    if status == "done" and metrics_file.is_file():
        m = json.loads(metrics_file.read_text())
        out.update(
            {
                k: m.get(k)
                for k in (
                    "test_rmse",
                    "test_rmse_level_shoulders",
                    "test_rmse_tilted_shoulders",
                    "time_capped",
                    "epochs",
                    "wall_s_total",
                )
            }
        )
    for key in ("error", "registered", "attempts", "aggregation", "model"):
        if record and record.get(key) is not None:
            out[key] = record[key]
    aggregated = run_dir / "aggregated" / "metrics.json"
    if status == "done" and "aggregation" in out and aggregated.is_file():
        out["aggregated_test_rmse"] = json.loads(aggregated.read_text()).get("test_rmse")
    return out


def cmd_train_worker(args: argparse.Namespace) -> int:
    """`neckhead worker --queue train`: a Celery worker of the train queue (one pool process by default)."""
    settings = _service_settings(args)
    if args.check:
        import socket

        host = socket.gethostname()
        alive = [w for w in _store(settings).workers() if w.startswith(f"{host}:")]
        print(f"{len(alive)} train pool process(es) of this host heartbeating: {', '.join(alive) or 'none'}")
        return 0 if alive else 1
    from neckhead.trainer_service.app import WORKER_ENV

    os.environ.update({**settings.env(), **WORKER_ENV})
    import uuid

    from neckhead.trainer_service.tasks import app

    argv = [
        "worker",
        "--pool",
        "prefork",
        "--concurrency",
        str(args.concurrency or 1),
        "--queues",
        settings.train_queue,
        "--hostname",
        f"neckhead-train-{uuid.uuid4().hex[:6]}@%h",
        "--loglevel",
        args.loglevel,
    ]
    if settings.embedded:
        argv += ["--without-mingle", "--without-gossip"]
    app.worker_main(argv)
    return 0
