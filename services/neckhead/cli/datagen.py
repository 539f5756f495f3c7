"""`neckhead datagen [status | resume]` and `neckhead worker`: the data farm."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neckhead.cli.common import (
    CliError,
    _check_model_args,
    _json_default,
    _model,
    check_dataset,
    check_out_dir,
    settings_checked,
)

if TYPE_CHECKING:
    from neckhead.datagen.settings import DatagenSettings

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def _datagen_settings(args: argparse.Namespace) -> DatagenSettings:
    """The farm's settings (NECKHEAD_* variables, --broker over them), checked; and the Celery app module imported
    under the same check, since it builds settings from the environment alone when imported."""
    from neckhead.datagen.settings import DatagenSettings

    overrides: dict[str, Any] = {}
    if getattr(args, "broker", None):
        overrides["broker_url"] = None if args.broker == "embedded" else args.broker
    with settings_checked():
        settings = DatagenSettings(**overrides)
        import neckhead.datagen.app  # noqa: F401
    return settings


def _workers(args: argparse.Namespace) -> int:
    return (os.cpu_count() or 1) if args.workers is None else int(args.workers)


def _check_new_out(out: str, job_id: str) -> None:
    """--out: a new or empty directory, or the same job's (partial) dataset; never another job's, never a file."""
    from neckhead.data.manifest import MANIFEST

    if "://" in out:
        return  # a remote store: checked by the coordinator before any shard is enqueued
    path = Path(out)
    check_out_dir(path, "--out")
    if (path / MANIFEST).exists():
        existing = check_dataset(path, "--out")
        if existing.get("job_id") != job_id:
            raise CliError(
                f"--out: {out} holds another job's data (job {existing.get('job_id')}, grid "
                f"{existing.get('grid', {}).get('name')!r}); choose an empty or new directory"
            )
    elif path.is_dir() and [p for p in path.iterdir() if not p.name.startswith(".")]:
        raise CliError(f"--out: {out} is not empty and not a neckhead dataset; choose an empty or new directory")


def _print_report(report: Any, as_json: bool) -> int:
    if as_json:
        print(json.dumps(report.to_dict(), indent=2, default=_json_default))
    else:
        print(
            f"{report.status}: {report.shards_committed}/{report.shards_total} shards, {report.poses:,} poses in "
            f"{report.out} (job {report.job_id}); computed {report.poses_computed:,} poses in {report.wall_s:.1f} s "
            f"= {report.poses_per_s:,.0f} poses/s on {report.workers} local worker process(es), broker "
            f"{report.broker}"
        )
        for dead in report.dead_letters:
            print(
                f"dead-lettered {dead['name']} after {dead['attempts']} attempt(s): {dead['reason']}: {dead['error']}"
            )
        if report.status != "complete":
            print(f"incomplete: fix the cause, then run `neckhead datagen resume {report.out}`")
    return 0 if report.status == "complete" else 1


def cmd_datagen(args: argparse.Namespace) -> int:
    from neckhead.biomech.statics import StaticsSettings
    from neckhead.data.grid import parse_grid
    from neckhead.datagen.core import JobSpec, ModelRef

    if args.grid is None or args.out is None:
        raise CliError("datagen needs --grid and --out (or a subcommand: status, resume)")
    grid = parse_grid(args.grid)
    settings = _datagen_settings(args)
    from neckhead.datagen.coordinator import run_job

    _check_model_args(args)
    model = _model(args)
    spec = JobSpec(grid, ModelRef.of(model, args.mjcf, args.head_body, args.base_body), StaticsSettings())
    _check_new_out(args.out, spec.job_id)
    workers = _workers(args)
    from neckhead.queue_common import redact

    broker = "embedded" if settings.embedded else redact(settings.broker_url or "")
    print(
        f"datagen: grid {grid.name} ({grid.n_poses:,} poses, {len(grid.shards())} shards), model {model.name}, "
        f"job {spec.job_id}, broker {broker}, {workers} local worker process(es)",
        file=sys.stderr,
    )
    report = run_job(spec, model, str(args.out), settings, workers, show_progress=not args.quiet)
    return _print_report(report, args.json)


def cmd_datagen_resume(args: argparse.Namespace) -> int:
    settings = _datagen_settings(args)
    from neckhead.datagen.coordinator import resume_job

    check_dataset(args.dir, "DIR")
    report = resume_job(str(args.dir), settings, _workers(args), show_progress=not args.quiet)
    return _print_report(report, args.json)


def cmd_datagen_status(args: argparse.Namespace) -> int:
    settings = _datagen_settings(args)
    from neckhead.datagen.coordinator import job_status

    check_dataset(args.dir, "DIR")
    status = job_status(str(args.dir), settings, verify=args.verify)
    if args.json:
        print(json.dumps(status, indent=2))
    else:
        _print_status(status)
    return 1 if status.get("verify_problems") else 0


def _print_status(status: dict[str, Any]) -> None:
    print(
        f"{status['out']}: job {status['job_id']}, grid {status['grid']}, manifest {status['manifest_status']}; "
        f"{status['shards_committed']}/{status['shards']} shards, {status['poses_committed']:,}/"
        f"{status['poses']:,} poses, {len(status['dead_letters'])} dead-lettered"
    )
    farm = status["farm"]
    if "error" in farm:
        print(f"farm: {farm['error']}")
    else:
        live = farm.get("live", {})
        rate = (
            f", last run {live['state']} at {float(live['poses_per_s']):,.0f} poses/s"
            if live.get("poses_per_s")
            else ""
        )
        from neckhead.queue_common import redact

        print(
            f"farm ({redact(farm['broker'])}): {farm['running']} running, {len(farm['workers_alive'])} worker "
            f"process(es) alive{rate}"
        )
    for problem in status.get("verify_problems", []):
        print(f"verify: {problem}")


def cmd_worker(args: argparse.Namespace) -> int:
    if args.loglevel.upper() not in LOG_LEVELS:
        raise CliError(f"--loglevel: unknown level {args.loglevel!r}; choose {', '.join(LOG_LEVELS)}")
    if getattr(args, "queue", "datagen") == "train":
        from neckhead.cli.train import cmd_train_worker

        return cmd_train_worker(args)
    settings = _datagen_settings(args)
    if args.check:
        return _worker_check(settings)
    from neckhead.datagen.app import WORKER_ENV, create_app

    os.environ.update({**settings.env(), **WORKER_ENV})
    app = create_app(settings)
    concurrency = args.concurrency or os.cpu_count() or 1
    argv = [
        "worker",
        "--pool",
        "prefork",
        "--concurrency",
        str(concurrency),
        "--queues",
        settings.queue,
        "--loglevel",
        args.loglevel,
    ]
    if settings.embedded:
        argv += ["--without-mingle", "--without-gossip"]
    app.worker_main(argv)
    return 0


def _worker_check(settings: DatagenSettings) -> int:
    import socket

    from neckhead.datagen.coordinator import check_broker

    host = socket.gethostname()
    alive = [w for w in check_broker(settings).snapshot("-").workers if w.startswith(f"{host}:")]
    print(f"{len(alive)} pool process(es) of this host heartbeating: {', '.join(alive) or 'none'}")
    return 0 if alive else 1
