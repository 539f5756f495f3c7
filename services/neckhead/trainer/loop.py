"""Train a controller network on a pose dataset: `neckhead train --data DIR --out RUN [--arch] [--preset]`.

The loop reads top to bottom in named phases:

    0. load      open and verify the dataset, split it by head pose, build the pair samplers (docs/architecture.md §3)
    1. pretrain  (sda only) greedy layer-wise: train layer k as a tied-weight denoising autoencoder on the codes of
                 layers < k, masking noise 0.1 (paper §3)
    2. finetune  the whole network, MSE on the 72 activations, early stopping on the validation loss
    3. evaluate  test MSE / RMSE on held-out head poses, level vs tilted shoulders
    4. export    model.onnx (checked against torch) + model.json (the model card)

Everything needed to continue is in RUN/checkpoint.pt after every epoch (written atomically; loaded with
weights_only=True): the config, the phase, weights, optimizer, both RNG states and the history, so a run killed
at any point resumes (`--resume`) to the same final weights. The config is saved in the checkpoint and the card.
"""

from __future__ import annotations

import math
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from neckhead.atomic import atomic_write
from neckhead.data.pairs import PairSampler, PairSpec, PoseTable, input_columns
from neckhead.data.reader import Dataset, DatasetError
from neckhead.errors import NeckheadError
from neckhead.trainer.config import TrainConfig
from neckhead.trainer.events import ProgressLog
from neckhead.trainer.models import ActivationNet, build_model, dae_stage

CHUNK_PAIRS = 65_536
"""Pairs are sampled in chunks of this many and then cut into mini-batches."""


class TrainingError(NeckheadError):
    """A user-facing training failure (bad dataset, incompatible checkpoint, NaN loss...)."""


class RunCancelledError(TrainingError):
    """The run was asked to stop (`should_stop`): it stopped right after a checkpoint; `--resume` continues it."""


@dataclass
class RunState:
    phase: str = "pretrain"
    layer: int = 0
    epoch: int = 0
    best_val: float = math.inf
    bad_epochs: int = 0
    lr: float = 0.0
    elapsed_s: float = 0.0
    time_capped: bool = False
    history: list[dict[str, Any]] = field(default_factory=list)


def _device(cfg: TrainConfig) -> torch.device:
    if cfg.device == "cuda" or (cfg.device == "auto" and torch.cuda.is_available()):
        if not torch.cuda.is_available():
            raise TrainingError("device cuda requested but CUDA is not available")
        return torch.device("cuda")
    return torch.device("cpu")


def _save_atomic(obj: dict[str, Any], path: Path) -> None:
    with atomic_write(path) as fh:
        torch.save(obj, fh)


@dataclass
class Data:
    dataset: Dataset
    train: PairSampler
    val: tuple[np.ndarray, np.ndarray]
    test: tuple[np.ndarray, np.ndarray]
    test_tilted: np.ndarray
    columns: list[str]

    @property
    def n_in(self) -> int:
        return int(self.val[0].shape[1])

    @property
    def n_out(self) -> int:
        return int(self.val[1].shape[1])


def load_data(data_url: str, cfg: TrainConfig, verify: bool = True) -> Data:
    """Phase 0: the dataset, checked, split by head pose, with fixed validation and test pairs."""
    try:
        dataset = Dataset(data_url)
    except DatasetError as exc:
        raise TrainingError(f"cannot train on {data_url}: {exc}") from exc
    if verify:
        problems = dataset.verify()
        if problems:
            raise TrainingError(f"dataset {data_url} is corrupt ({len(problems)} problem(s)): {problems[:3]}")
    spec = PairSpec(inputs=cfg.pair_inputs, max_error_deg=cfg.max_error_deg)  # type: ignore[arg-type]
    tables = {}
    for split in ("train", "val", "test"):
        try:
            tables[split] = PoseTable.from_dataset(dataset, split)
        except ValueError as exc:
            raise TrainingError(f"dataset {data_url} has no usable {split} poses: {exc}") from exc
    test = PairSampler(tables["test"], spec)
    i, j = test.sample_indices(cfg.test_pairs, np.random.default_rng(cfg.seed + 2))
    tx, ty = test.make_inputs(i, j)
    t = tables["test"]
    tilted = (np.abs(t.shoulder_pitch_rad[i]) > 1e-9) | (np.abs(t.shoulder_roll_rad[i]) > 1e-9)
    return Data(
        dataset,
        PairSampler(tables["train"], spec),
        PairSampler(tables["val"], spec).fixed(cfg.val_pairs, cfg.seed + 1),
        (tx, ty),
        tilted,
        input_columns(spec.inputs, dataset.muscle_names, tables["train"].has_tone),
    )


def _optimizer(cfg: TrainConfig, params: Any, lr: float) -> torch.optim.Optimizer:
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=lr)
    return torch.optim.Adam(params, lr=lr)


def _batches(sampler: PairSampler, cfg: TrainConfig, rng: np.random.Generator, device: torch.device) -> Any:
    """One epoch of freshly sampled pairs, as (x, y) mini-batches on the device."""
    remaining = cfg.pairs_per_epoch
    while remaining > 0:
        n = min(CHUNK_PAIRS, remaining)
        x, y = sampler.sample(n, rng)
        xt, yt = torch.from_numpy(x).to(device), torch.from_numpy(y).to(device)
        for start in range(0, n, cfg.batch_size):
            yield xt[start : start + cfg.batch_size], yt[start : start + cfg.batch_size]
        remaining -= n


def _descend(opt: torch.optim.Optimizer, loss: torch.Tensor) -> float:
    """One gradient step on `loss`; returns its value."""
    opt.zero_grad(set_to_none=True)
    loss.backward()  # type: ignore[no-untyped-call]
    opt.step()
    return float(loss.detach())


@torch.no_grad()
def mse(model: nn.Module, x: np.ndarray, y: np.ndarray, device: torch.device) -> float:
    model.eval()
    total = 0.0
    for start in range(0, len(x), 16384):
        xb = torch.from_numpy(x[start : start + 16384]).to(device)
        yb = torch.from_numpy(y[start : start + 16384]).to(device)
        total += float(((model(xb) - yb) ** 2).sum())
    return float(total / (len(x) * y.shape[1]))


class Trainer:
    """One run directory: phases, checkpoints, progress."""

    def __init__(
        self,
        data: Data,
        cfg: TrainConfig,
        run_dir: Path,
        dataset_url: str,
        progress: bool = True,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.data, self.cfg, self.run_dir, self.progress = data, cfg, run_dir, progress
        self.should_stop = should_stop
        """Asked after every checkpoint: True stops the run there (RunCancelledError), resumable."""
        self.dataset_url = dataset_url
        self.device = _device(cfg)
        torch.set_num_threads(cfg.threads or os.cpu_count() or 1)
        torch.manual_seed(cfg.seed)
        self.model: ActivationNet = build_model(cfg, data.n_in, data.n_out).to(self.device)
        stats_x, _ = data.train.fixed(min(100_000, cfg.pairs_per_epoch), cfg.seed + 3)
        self.model.normalize.set_stats(torch.from_numpy(stats_x).to(self.device))
        self.rng = np.random.default_rng(cfg.seed)
        self.state = RunState(phase="pretrain" if cfg.pretrain else "finetune", lr=cfg.finetune_lr)
        self.stage: nn.Module | None = None
        self.opt: torch.optim.Optimizer | None = None
        self.best_weights: dict[str, torch.Tensor] | None = None
        self.t_start = time.perf_counter()
        self.log = ProgressLog(run_dir, run_dir.name)
        self.checkpoint = run_dir / "checkpoint.pt"

    # --- checkpoints ---
    def _identity(self) -> dict[str, Any]:
        cfg = self.cfg.to_dict()
        for volatile in ("time_cap_s", "threads", "device"):
            cfg.pop(volatile)
        return {"config": cfg, "dataset_id": self.data.dataset.job_id}

    def save(self) -> None:
        blob: dict[str, Any] = {
            "identity": self._identity(),
            "config": self.cfg.to_dict(),
            "state": self.state.__dict__,
            "model": self.model.state_dict(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "stage": self.stage.state_dict() if self.stage is not None else None,
            "opt": self.opt.state_dict() if self.opt is not None else None,
            "best": self.best_weights,
        }
        _save_atomic(blob, self.checkpoint)

    def load(self) -> None:
        try:
            blob = torch.load(self.checkpoint, weights_only=True, map_location=self.device)
        except Exception as exc:
            raise TrainingError(f"cannot read checkpoint {self.checkpoint}: {exc}") from exc
        if blob.get("identity") != self._identity():
            theirs, ours = blob.get("identity", {}), self._identity()
            diff = [k for k in ours["config"] if theirs.get("config", {}).get(k) != ours["config"][k]]
            if theirs.get("dataset_id") != ours["dataset_id"]:
                diff.append("dataset")
            raise TrainingError(
                f"checkpoint {self.checkpoint} is from an incompatible run (differs in: "
                f"{', '.join(diff) or 'format'}); use another --out or the same settings"
            )
        self.model.load_state_dict(blob["model"])
        self.state = RunState(**blob["state"])
        self.rng.bit_generator.state = blob["rng"]
        torch.set_rng_state(blob["torch_rng"])
        self.best_weights = blob["best"]
        self._make_stage_and_opt()
        if blob["stage"] is not None and self.stage is not None:
            self.stage.load_state_dict(blob["stage"])
        if blob["opt"] is not None and self.opt is not None:
            self.opt.load_state_dict(blob["opt"])
        self.t_start -= self.state.elapsed_s

    def _make_stage_and_opt(self) -> None:
        if self.state.phase == "pretrain":
            self.stage = dae_stage(self.model, self.state.layer, self.cfg.masking_noise).to(self.device)
            self.opt = _optimizer(self.cfg, self.stage.parameters(), self.cfg.pretrain_lr)
        elif self.state.phase == "finetune":
            self.stage = None
            self.opt = _optimizer(self.cfg, self.model.parameters(), self.state.lr)
        else:
            self.stage, self.opt = None, None

    # --- phases ---
    def _capped(self) -> bool:
        if self.cfg.time_cap_s > 0 and time.perf_counter() - self.t_start > self.cfg.time_cap_s:
            self.state.time_capped = True
        return self.state.time_capped

    def _epoch(self, desc: str, step: Any) -> float:
        """Run one epoch of mini-batches through `step(x, y) -> loss`; returns the mean loss."""
        n_batches = math.ceil(self.cfg.pairs_per_epoch / self.cfg.batch_size)
        total, count, t0 = 0.0, 0, time.perf_counter()
        bar = tqdm(total=n_batches, desc=desc, unit="batch", disable=not self.progress, mininterval=1.0, leave=False)
        for x, y in _batches(self.data.train, self.cfg, self.rng, self.device):
            loss = step(x, y)
            if not math.isfinite(loss):
                bar.close()
                raise TrainingError(
                    f"loss became {loss} in {desc}; the last checkpoint is kept — lower the "
                    "learning rate or check the dataset"
                )
            total += loss
            count += 1
            bar.update(1)
            if count % 200 == 0:
                bar.set_postfix(loss=f"{total / count:.5f}")
            if self._capped():
                break
        bar.close()
        self.samples_per_s = count * self.cfg.batch_size / max(1e-9, time.perf_counter() - t0)
        return total / max(1, count)

    def pretrain_layer(self) -> None:
        """Phase 1, layer k: a tied-weight denoising autoencoder on the codes of layers < k."""
        k = self.state.layer
        assert self.stage is not None and self.opt is not None
        stage, opt = self.stage, self.opt

        def step(x: torch.Tensor, _y: torch.Tensor) -> float:
            with torch.no_grad():
                h = self.model.encode(x, k)
            stage.train()
            return _descend(opt, nn.functional.mse_loss(stage(h), h))

        loss = self._epoch(f"pretrain layer {k + 1}/{len(self.cfg.hidden)} epoch {self.state.epoch + 1}", step)
        self._record("pretrain", layer=k + 1, loss=loss)
        self.state.epoch += 1
        if self.state.epoch >= self.cfg.pretrain_epochs_per_layer:
            self.state.layer += 1
            self.state.epoch = 0
            if self.state.layer >= len(self.cfg.hidden):
                self.state.phase = "finetune"
            self._make_stage_and_opt()

    def finetune_epoch(self) -> None:
        """Phase 2: supervised fine-tuning of the whole network, with early stopping on the validation loss."""
        assert self.opt is not None
        model, opt = self.model, self.opt

        def step(x: torch.Tensor, y: torch.Tensor) -> float:
            model.train()
            return _descend(opt, nn.functional.mse_loss(model(x), y))

        loss = self._epoch(f"finetune epoch {self.state.epoch + 1}", step)
        val = mse(model, *self.data.val, self.device)
        improved = self.state.best_val - val
        if improved > self.cfg.early_stop_rel_improvement * self.state.best_val or not math.isfinite(
            self.state.best_val
        ):
            self.state.best_val = val
            self.state.bad_epochs = 0
            self.best_weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            self.state.bad_epochs += 1
            if self.cfg.lr_decay_on_plateau < 1.0:
                self.state.lr *= self.cfg.lr_decay_on_plateau
                for group in opt.param_groups:
                    group["lr"] = self.state.lr
        self._record("finetune", loss=loss, val_mse=val, lr=self.state.lr)
        self.state.epoch += 1
        if self.state.bad_epochs >= self.cfg.early_stop_patience or self.state.epoch >= self.cfg.finetune_max_epochs:
            self.state.phase = "evaluate"

    def _record(self, phase: str, **fields: Any) -> None:
        elapsed = time.perf_counter() - self.t_start
        self.state.elapsed_s = elapsed
        entry = {
            "phase": phase,
            "epoch": self.state.epoch + 1,
            "elapsed_s": round(elapsed, 2),
            "samples_per_s": round(self.samples_per_s),
            **fields,
        }
        self.state.history.append(entry)
        self.log.emit("epoch", **entry, eta_s=self._eta_s(elapsed))
        if self.progress:
            shown = ", ".join(f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}" for k, v in entry.items())
            tqdm.write(shown)

    def _eta_s(self, elapsed: float) -> float | None:
        """Seconds of training left at most: the epochs the schedule still allows (early stopping may end it sooner)
        at the mean epoch time so far, capped by the time cap. None before any epoch."""
        done = len(self.state.history)
        if done == 0:
            return None
        cfg, st = self.cfg, self.state
        left_finetune = cfg.finetune_max_epochs
        left_pretrain = 0
        if st.phase == "pretrain" or (st.history[-1]["phase"] == "pretrain"):
            layers_left = len(cfg.hidden) - st.layer
            left_pretrain = max(0, layers_left * cfg.pretrain_epochs_per_layer - st.epoch - 1)
        else:
            left_finetune = max(0, cfg.finetune_max_epochs - st.epoch - 1)
        eta = (left_pretrain + left_finetune) * elapsed / done
        if cfg.time_cap_s > 0:
            eta = min(eta, max(0.0, cfg.time_cap_s - elapsed))
        return round(eta, 1)

    def run(self) -> dict[str, Any]:
        """Phases 1-3; returns the evaluation metrics."""
        if self.opt is None and self.state.phase != "evaluate":
            self._make_stage_and_opt()
        self.log.emit("start", phase=self.state.phase, config=self.cfg.to_dict())
        while self.state.phase in ("pretrain", "finetune"):
            if self.state.phase == "pretrain":
                self.pretrain_layer()
            else:
                self.finetune_epoch()
            if self.state.time_capped:
                self.state.phase = "evaluate"
            self.state.elapsed_s = time.perf_counter() - self.t_start
            self.save()
            if self.should_stop is not None and self.state.phase in ("pretrain", "finetune") and self.should_stop():
                self.log.emit(
                    "cancelled",
                    phase=self.state.phase,
                    layer=self.state.layer,
                    epoch=self.state.epoch,
                    elapsed_s=round(self.state.elapsed_s, 2),
                )
                raise RunCancelledError(
                    f"run {self.run_dir.name} cancelled at its checkpoint ({self.state.phase}, "
                    f"{len(self.state.history)} epoch(s) done); --resume continues it"
                )
        if self.best_weights is not None:
            self.model.load_state_dict(self.best_weights)
        return self.evaluate()

    def evaluate(self) -> dict[str, Any]:
        """Phase 3: held-out head poses; level and tilted shoulders separately."""
        tx, ty = self.data.test
        tilted = self.data.test_tilted
        test = mse(self.model, tx, ty, self.device)
        metrics: dict[str, Any] = {
            "test_mse": test,
            "test_rmse": math.sqrt(test),
            "test_rmse_level_shoulders": math.sqrt(mse(self.model, tx[~tilted], ty[~tilted], self.device))
            if (~tilted).any()
            else None,
            "test_rmse_tilted_shoulders": math.sqrt(mse(self.model, tx[tilted], ty[tilted], self.device))
            if tilted.any()
            else None,
            "val_mse": mse(self.model, *self.data.val, self.device),
            "test_pairs": len(tx),
            "wall_s": time.perf_counter() - self.t_start,
            "time_capped": self.state.time_capped,
            "epochs": {
                "pretrain": sum(1 for h in self.state.history if h["phase"] == "pretrain"),
                "finetune": sum(1 for h in self.state.history if h["phase"] == "finetune"),
            },
        }
        self.log.emit("evaluate", **metrics)
        return metrics


def new_run_id() -> str:
    return uuid.uuid4().hex[:8]
