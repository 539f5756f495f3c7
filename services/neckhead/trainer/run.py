"""A whole training run: config -> run directory -> phases -> model.onnx + model.json (+ registry version)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neckhead.atomic import write_text_atomic
from neckhead.modelcard.card import ModelCard, build_card, write_card
from neckhead.trainer.config import TrainConfig
from neckhead.trainer.export import export_onnx
from neckhead.trainer.loop import Trainer, TrainingError, load_data

INPUT_NAME = "input"
OUTPUT_NAME = "activations"


@dataclass
class RunResult:
    run_dir: Path
    metrics: dict[str, Any]
    card: ModelCard
    wall_s: float


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    """`obj` as indented JSON at `path`, atomically (a unique temporary, removed if anything fails)."""
    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def prepare_run_dir(run_dir: Path, resume: bool) -> None:
    if run_dir.exists() and any(run_dir.iterdir()):
        if not resume:
            raise TrainingError(f"{run_dir} already holds a run; pass --resume to continue it or choose another --out")
        if not (run_dir / "checkpoint.pt").is_file():
            raise TrainingError(f"--resume: {run_dir} has no checkpoint.pt")
    elif resume:
        raise TrainingError(f"--resume: {run_dir} does not exist or is empty")
    run_dir.mkdir(parents=True, exist_ok=True)


def train_run(
    data_url: str,
    run_dir: Path,
    cfg: TrainConfig,
    resume: bool = False,
    progress: bool = True,
    verify_data: bool = True,
    should_stop: Callable[[], bool] | None = None,
) -> RunResult:
    """Train, evaluate and export; everything lands in `run_dir`.

    `should_stop` is asked after every checkpoint; True stops the run there with RunCancelledError (resumable)."""
    t0 = time.perf_counter()
    prepare_run_dir(run_dir, resume)
    data = load_data(data_url, cfg, verify=verify_data)
    trainer = Trainer(data, cfg, run_dir, data_url, progress=progress, should_stop=should_stop)
    if resume:
        trainer.load()
    else:
        _write_json(
            run_dir / "config.json", {"config": cfg.to_dict(), "dataset": data_url, "dataset_id": data.dataset.job_id}
        )
    metrics = trainer.run()
    return export_run(trainer, metrics, data_url, time.perf_counter() - t0)


def export_run(trainer: Trainer, metrics: dict[str, Any], data_url: str, wall_s: float) -> RunResult:
    """Phase 4: ONNX (checked against torch on real test inputs) and the model card."""
    run_dir, cfg, data = trainer.run_dir, trainer.cfg, trainer.data
    model = trainer.model.cpu().eval()
    example = np.ascontiguousarray(data.test[0][:512])
    onnx_info = export_onnx(model, example, run_dir / "model.onnx", input_name=INPUT_NAME, output_name=OUTPUT_NAME)
    manifest = data.dataset.manifest
    card = build_card(
        name=run_dir.name,
        arch=cfg.arch,
        preset=cfg.preset,
        anatomy_hash=manifest["model"]["anatomy_hash"],
        dataset={
            "id": data.dataset.job_id,
            "url": data_url,
            "grid": manifest["grid"]["name"],
            "n_samples": data.dataset.n_samples,
        },
        inputs=[
            {
                "name": INPUT_NAME,
                "shape": [None, data.n_in],
                "dtype": "float32",
                "units": "radians (angles), activation 0..1 (activations), unit vector (directions)"
                + (", muscle tone 0..1 (tone, last: trained on a tone axis)" if data.columns[-1:] == ["tone"] else ""),
                "columns": data.columns,
            }
        ],
        outputs=[
            {
                "name": OUTPUT_NAME,
                "shape": [None, data.n_out],
                "dtype": "float32",
                "units": "activation (0..1)",
                "columns": data.dataset.muscle_names,
            }
        ],
        metrics={k: v for k, v in metrics.items() if isinstance(v, int | float) and not isinstance(v, bool)},
        training={
            "config": cfg.to_dict(),
            "wall_s": wall_s,
            "device": str(trainer.device),
            "torch": torch.__version__,
            "epochs": sum(metrics["epochs"].values()),
            "epochs_by_phase": metrics["epochs"],
            "time_capped": metrics["time_capped"],
            "history": trainer.state.history,
        },
        onnx=onnx_info,
        created_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    )
    write_card(card, run_dir / "model.json")
    _write_json(run_dir / "metrics.json", {**metrics, "wall_s_total": wall_s})
    trainer.log.emit("exported", onnx=onnx_info, wall_s=wall_s)
    return RunResult(run_dir, metrics, card, wall_s)
