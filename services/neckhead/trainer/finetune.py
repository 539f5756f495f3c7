"""Fine-tune a trained model on extra labelled states (the closed-loop aggregation of the control issue, DAgger).

The control loop rolls a controller out, labels the states it visits with the static optimum of the desired pose,
and calls `fine_tune_on_states` with those (input, target) rows: the model keeps learning from the static pairs
too (`static_fraction` of every batch), so it does not forget them. The result is a new run directory with its
own model.onnx and model card whose training history records the parent model.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from neckhead.modelcard.card import ModelCard, read_card
from neckhead.trainer.config import TrainConfig
from neckhead.trainer.loop import Data, Trainer, TrainingError, _descend, load_data, mse
from neckhead.trainer.run import RunResult, export_run, prepare_run_dir


def fine_tune_on_states(
    parent_run: Path,
    data_url: str,
    inputs: np.ndarray,
    targets: np.ndarray,
    out_dir: Path,
    epochs: int = 5,
    lr: float = 5e-4,
    static_fraction: float = 0.5,
    progress: bool = False,
    heldout: tuple[np.ndarray, np.ndarray] | None = None,
    weights: np.ndarray | None = None,
) -> RunResult:
    """Continue training `parent_run`'s model on (inputs, targets) mixed with static pairs; export to `out_dir`.

    The result's metrics hold `states_mse` (on the states it was trained on) and, when `heldout` (inputs, targets)
    rows are given, `heldout_states_mse` on those: states it never trained on (the honest figure). `weights` (one
    per extra state, >= 0) draws the extra states in proportion to them instead of uniformly: the aggregation's
    push transients, where the loop is most sensitive to a command error.
    """
    t0 = time.perf_counter()
    parent_card = read_card(parent_run / "model.json")
    blob = torch.load(parent_run / "checkpoint.pt", weights_only=True, map_location="cpu")
    cfg = TrainConfig.from_dict(blob["config"])
    inputs, targets = _extra_states(inputs, targets)
    if heldout is not None:
        heldout = _heldout_states(heldout, inputs, targets)
    probabilities = None if weights is None else _draw_probabilities(weights, len(inputs))
    if not 0.0 <= static_fraction < 1.0:
        raise TrainingError(f"static_fraction must be in [0, 1), got {static_fraction}")
    prepare_run_dir(out_dir, resume=False)
    tune_cfg = replace(cfg, time_cap_s=0.0, pretrain=False)
    data = load_data(data_url, tune_cfg, verify=False)
    _check_fits_parent(data, parent_card, inputs, targets)
    trainer = Trainer(data, tune_cfg, out_dir, data_url, progress=progress)
    trainer.model.load_state_dict(blob["best"] or blob["model"])
    history = _tune(
        trainer,
        cfg,
        inputs,
        targets,
        epochs=epochs,
        lr=lr,
        static_fraction=static_fraction,
        probabilities=probabilities,
    )
    trainer.state.history = [
        *blob["state"]["history"],
        {
            "phase": "aggregate",
            "step": 0,
            "parent_model_sha256": parent_card["onnx"]["sha256"],
            "extra_states": len(inputs),
        },
        *history,
    ]
    trainer.state.phase = "done"
    trainer.save()
    metrics = trainer.evaluate()
    metrics["states_mse"] = mse(trainer.model, inputs, targets, trainer.device)
    if heldout is not None:
        metrics["heldout_states_mse"] = mse(trainer.model, *heldout, trainer.device)
    return export_run(trainer, metrics, data_url, time.perf_counter() - t0)


def _extra_states(inputs: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The extra states as contiguous float32 (n, n_in) and (n, n_out) arrays, n > 0, all finite."""
    inputs = np.ascontiguousarray(inputs, dtype=np.float32)
    targets = np.ascontiguousarray(targets, dtype=np.float32)
    if inputs.ndim != 2 or targets.ndim != 2 or len(inputs) != len(targets) or len(inputs) == 0:
        raise TrainingError(
            f"extra states need matching (n, n_in) inputs and (n, n_out) targets, got "
            f"{inputs.shape} and {targets.shape}"
        )
    if not (np.isfinite(inputs).all() and np.isfinite(targets).all()):
        raise TrainingError("extra states hold non-finite values")
    return inputs, targets


def _draw_probabilities(weights: np.ndarray, n: int) -> np.ndarray:
    """The extra states' draw probabilities from their weights: n finite weights >= 0, not all zero."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise TrainingError(f"weights need {n} finite values >= 0, not all zero, got shape {w.shape}")
    out: np.ndarray = w / w.sum()
    return out


def _heldout_states(
    heldout: tuple[np.ndarray, np.ndarray], inputs: np.ndarray, targets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The held-out (inputs, targets) as float32, as wide as the extra states, n > 0, all finite."""
    heldout = (np.ascontiguousarray(heldout[0], dtype=np.float32), np.ascontiguousarray(heldout[1], dtype=np.float32))
    if (
        heldout[0].shape[1:] != inputs.shape[1:]
        or heldout[1].shape[1:] != targets.shape[1:]
        or len(heldout[0]) != len(heldout[1])
        or len(heldout[0]) == 0
    ):
        raise TrainingError(
            f"held-out states need (n, {inputs.shape[1]}) inputs and (n, {targets.shape[1]}) "
            f"targets, got {heldout[0].shape} and {heldout[1].shape}"
        )
    if not (np.isfinite(heldout[0]).all() and np.isfinite(heldout[1]).all()):
        raise TrainingError("held-out states hold non-finite values")
    return heldout


def _check_fits_parent(data: Data, parent_card: ModelCard, inputs: np.ndarray, targets: np.ndarray) -> None:
    """The dataset was made with the parent's anatomy, and the extra states are as wide as the model's I/O."""
    if data.dataset.manifest["model"]["anatomy_hash"] != parent_card["anatomy_hash"]:
        raise TrainingError(
            "anatomy hash mismatch between the dataset and the parent model: "
            f"{data.dataset.manifest['model']['anatomy_hash'][:12]} vs "
            f"{parent_card['anatomy_hash'][:12]}"
        )
    if inputs.shape[1] != data.n_in or targets.shape[1] != data.n_out:
        raise TrainingError(
            f"extra states have {inputs.shape[1]} inputs / {targets.shape[1]} outputs, the model "
            f"takes {data.n_in} / {data.n_out}"
        )


def _tune(
    trainer: Trainer,
    cfg: TrainConfig,
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    epochs: int,
    lr: float,
    static_fraction: float,
    probabilities: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """Adam steps on batches of extra states plus `static_fraction` static pairs; the history rows, once per epoch."""
    data, model, device = trainer.data, trainer.model, trainer.device
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    rng = np.random.default_rng(cfg.seed + 17)
    batch = cfg.batch_size
    n_static = round(batch * static_fraction)
    steps = max(1, math.ceil(epochs * len(inputs) / max(1, batch - n_static)))
    history: list[dict[str, Any]] = []
    for step in range(steps):
        if probabilities is None:
            pick = rng.integers(0, len(inputs), batch - n_static)
        else:
            pick = rng.choice(len(inputs), batch - n_static, p=probabilities)
        xs, ys = [inputs[pick]], [targets[pick]]
        if n_static:
            sx, sy = data.train.sample(n_static, rng)
            xs.append(sx)
            ys.append(sy)
        x = torch.from_numpy(np.concatenate(xs)).to(device)
        y = torch.from_numpy(np.concatenate(ys)).to(device)
        model.train()
        loss = nn.functional.mse_loss(model(x), y)
        if not torch.isfinite(loss):
            raise TrainingError(f"loss became {float(loss)} while fine-tuning; nothing was written")
        _descend(opt, loss)
        if (step + 1) % max(1, steps // epochs) == 0:
            history.append(
                {
                    "phase": "aggregate",
                    "step": step + 1,
                    "loss": float(loss.detach()),
                    "states_mse": mse(model, inputs, targets, device),
                    "val_mse": mse(model, *data.val, device),
                }
            )
    return history
