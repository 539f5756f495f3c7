"""`neckhead train`: every flag checked (run dir, dataset, registry name and directory) before training starts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neckhead.cli.common import CliError, _check_model_args, _model, check_dataset, check_out_dir, is_nonempty_dir

if TYPE_CHECKING:
    from neckhead.trainer.config import TrainConfig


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
        raise CliError(f"--resume: {run_dir} was started with other settings (differs in: {', '.join(diff)}); "
                       "use the same flags or another --out")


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
        check_out_dir(args.register, "--register")
    elif args.name is not None:
        raise CliError("--name is the registry name: it needs --register DIR")
    if args.aggregate:
        _check_model_args(args)
    return cfg


def cmd_train(args: argparse.Namespace) -> int:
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
    return {"run": str(args.out), "arch": card["arch"], "preset": card["preset"],
            "test_rmse": card["metrics"].get("test_rmse"), "trained": "earlier", "onnx_sha256": card["onnx"]["sha256"]}


def _train(args: argparse.Namespace, cfg: TrainConfig) -> dict[str, Any]:
    from neckhead.trainer.run import train_run

    result = train_run(str(args.data), args.out, cfg, resume=args.resume, progress=not args.quiet,
                       verify_data=not args.no_verify)
    m = result.metrics
    return {"run": str(result.run_dir), "arch": cfg.arch, "preset": cfg.preset, "wall_s": round(result.wall_s, 1),
            "test_rmse": m["test_rmse"], "test_rmse_level_shoulders": m["test_rmse_level_shoulders"],
            "test_rmse_tilted_shoulders": m["test_rmse_tilted_shoulders"], "time_capped": m["time_capped"],
            "epochs": m["epochs"], "onnx_sha256": result.card["onnx"]["sha256"]}


def _aggregate(args: argparse.Namespace, model: Any, summary: dict[str, Any]) -> Path:
    from neckhead.control.aggregate import AggregateSettings, aggregate

    agg = aggregate(args.out, str(args.data), model,
                    AggregateSettings(rounds=args.aggregate, scenarios_per_round=args.aggregate_scenarios,
                                      scenario_duration_s=args.aggregate_duration_s, seed=args.seed))
    summary["aggregated"] = {"model": str(agg.final_dir), "rounds": len(agg.rounds), "wall_s": round(agg.wall_s, 1),
                             "states": agg.rounds[-1]["total_states"],
                             "rollout_head_error_rms_deg_by_round": [r["rollout_head_error_rms_deg_mean"]
                                                                     for r in agg.rounds]}
    return Path(agg.final_dir)
