"""`neckhead bench train`: the paper's Fig. 4 (validation error vs depth, with and without pretraining) and the
static accuracy of an exported model in the physics (predicted activations + reflex, from pose i to pose j).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from neckhead.bench.report import check, verdict
from neckhead.biomech.frames import angle_between, angles_between, base_rotations, directions
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.reflex import ReflexGains, StretchReflex
from neckhead.biomech.statics import StaticOptimizer
from neckhead.data.pairs import PairSampler, PairSpec, PoseTable
from neckhead.data.reader import Dataset

TARGETS = {"static_accuracy_median_deg": 1.0, "static_accuracy_p95_deg": 3.0}


def acceptance(result: dict[str, Any]) -> dict[str, Any]:
    """The static-accuracy targets on a `bench train` result (pure; `not measured` without a `--model` run)."""
    network = (result.get("static_accuracy") or {}).get("network")
    checks: dict[str, Any] = {}
    for name, key in (("static_accuracy_median_deg", "median_deg"), ("static_accuracy_p95_deg", "p95_deg")):
        value = None if network is None else network.get(key)
        ok = None if value is None else math.isfinite(value) and value <= TARGETS[name]
        checks[name] = check(ok, target=TARGETS[name], measured=value)
    checks["verdict"] = verdict(checks.values())
    return checks


@dataclass(frozen=True)
class StaticAccuracyConfig:
    pairs: int = 500
    duration_s: float = 2.0
    seed: int = 11
    gains: ReflexGains = field(default_factory=ReflexGains)
    oracle: bool = True
    """Also run the exact static optimum of pose j (the best any network could do with this reflex)."""
    reflex_only: bool = True
    """Also run no network at all: keep pose i's activations, only the reflex pulls toward j's lengths."""


def _simulate(
    model: NeckModel,
    opt: StaticOptimizer,
    data: mujoco.MjData,
    reflex: StretchReflex,
    start_qpos: np.ndarray,
    start_act: np.ndarray,
    voluntary: np.ndarray,
    target_lengths: np.ndarray,
    tilt: tuple[float, float],
    target_dir_world: np.ndarray,
    duration_s: float,
) -> float:
    """Final angle (deg) between the head's forward axis and the target direction after `duration_s`."""
    m = model.mj
    mujoco.mj_resetData(m, data)
    data.qpos[:] = start_qpos
    model.set_shoulder_tilt(data, *tilt)
    ids = model.muscle_ids
    data.act[m.actuator_actadr[ids]] = start_act
    for a in model.eye_actuator_ids:
        data.ctrl[a] = data.qpos[m.jnt_qposadr[m.actuator_trnid[a, 0]]]
    mujoco.mj_forward(m, data)
    reflex.set_target(voluntary, target_lengths)
    for _ in range(round(duration_s / m.opt.timestep)):
        mujoco.mj_step1(m, data)
        reflex.apply(data)
        mujoco.mj_step2(m, data)
    if not np.all(np.isfinite(data.qpos)):
        return math.inf
    fwd = data.xmat[model.head_body_id].reshape(3, 3) @ model.head_forward_local
    return math.degrees(angle_between(fwd, target_dir_world))


def _stats(errors: np.ndarray) -> dict[str, float]:
    return {
        "median_deg": float(np.median(errors)),
        "p95_deg": float(np.percentile(errors, 95)),
        "max_deg": float(np.max(errors)),
        "mean_deg": float(np.mean(errors)),
    }


def static_accuracy(
    model_dir: Path,
    data_url: str,
    cfg: StaticAccuracyConfig = StaticAccuracyConfig(),
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """For test pairs (i, j): start at pose i, drive the network's activations for j with the reflex toward j's
    muscle lengths, and measure the final head error to j's direction."""
    import onnxruntime as ort

    from neckhead.modelcard.card import read_card, verify_onnx

    card = read_card(model_dir / "model.json")
    verify_onnx(card, model_dir / "model.onnx")
    if card["arch"] not in ("sda", "mlp", "state", "shallow"):
        raise ValueError(f"unknown arch {card['arch']!r}")
    dataset = Dataset(data_url)
    if dataset.manifest["model"]["anatomy_hash"] != card["anatomy_hash"]:
        raise ValueError("anatomy hash mismatch between the dataset and the model")
    inputs = {"sda": "activations", "mlp": "activations", "state": "state", "shallow": "target"}[card["arch"]]
    table = PoseTable.from_dataset(dataset, "test")
    sampler = PairSampler(table, PairSpec(inputs=inputs))  # type: ignore[arg-type]
    i, j = sampler.fixed_indices(cfg.pairs, cfg.seed)
    x, y = sampler.make_inputs(i, j)
    session = ort.InferenceSession(str(model_dir / "model.onnx"), providers=["CPUExecutionProvider"])
    (pred,) = session.run([card["outputs"][0]["name"]], {card["inputs"][0]["name"]: x})
    model = builtin_model()
    if model.anatomy_hash != card["anatomy_hash"]:
        raise ValueError("the built-in model's anatomy differs from the model card's")
    opt = StaticOptimizer(model)
    data = mujoco.MjData(model.mj)
    reflex = StretchReflex(model, cfg.gains)
    variants: dict[str, np.ndarray] = {"network": np.asarray(pred, dtype=np.float64)}
    if cfg.oracle:
        variants["oracle"] = y.astype(np.float64)
    if cfg.reflex_only:
        variants["reflex_only"] = table.activations[i].astype(np.float64)
    errors: dict[str, list[float]] = {k: [] for k in variants}
    t0 = time.perf_counter()
    for n, (a, b) in enumerate(zip(i, j, strict=True)):
        tilt = (float(table.shoulder_pitch_rad[a]), float(table.shoulder_roll_rad[a]))
        qpos_i = opt.pose_qpos(float(table.yaw_rad[a]), float(table.pitch_rad[a]))
        qpos_j = opt.pose_qpos(float(table.yaw_rad[b]), float(table.pitch_rad[b]))
        lengths_j = opt.problem(qpos_j, *tilt).muscle_lengths
        rot = base_rotations(np.array([tilt[0]]), np.array([tilt[1]]))[0]
        target = rot @ directions(table.yaw_rad[b : b + 1], table.pitch_rad[b : b + 1])[0]
        start_act = table.activations[a].astype(np.float64)
        for name, acts in variants.items():
            errors[name].append(
                _simulate(model, opt, data, reflex, qpos_i, start_act, acts[n], lengths_j, tilt, target, cfg.duration_s)
            )
        if (n + 1) % 100 == 0:
            log(f"  static accuracy: {n + 1}/{len(i)} pairs, {time.perf_counter() - t0:.0f} s")
    pair_error = np.degrees(
        angles_between(
            directions(table.yaw_rad[i], table.pitch_rad[i]), directions(table.yaw_rad[j], table.pitch_rad[j])
        )
    )
    return {
        "pairs": len(i),
        "duration_s": cfg.duration_s,
        "reflex": cfg.gains.to_dict(),
        "start_error_deg": _stats(pair_error),
        **{name: _stats(np.asarray(e)) for name, e in errors.items()},
        "activation_rmse": float(np.sqrt(np.mean((variants["network"] - y) ** 2))),
        "model": card["name"],
        "arch": card["arch"],
    }


@dataclass(frozen=True)
class Fig4Config:
    """Paper Fig. 4: networks of increasing depth, trained with and without pretraining on the same pairs."""

    depths: tuple[int, ...] = (1, 2, 3, 4, 5)
    width: int = 400
    pairs_per_epoch: int = 100_000
    finetune_epochs: int = 6
    """The README's Fig. 4 table: 6 fine-tuning epochs of 100,000 pairs."""
    pretrain_epochs_per_layer: int = 1
    batch_size: int = 1024
    include_shallow: bool = True
    seed: int = 0


def fig4_curves(data_url: str, cfg: Fig4Config, work: Path, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Validation-error curves per fine-tuning epoch for every (depth, pretraining) pair, plus the shallow net."""
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.loop import Trainer, load_data

    common = {
        "pairs_per_epoch": cfg.pairs_per_epoch,
        "finetune_max_epochs": cfg.finetune_epochs,
        "early_stop_patience": cfg.finetune_epochs + 1,
        "pretrain_epochs_per_layer": cfg.pretrain_epochs_per_layer,
        "batch_size": cfg.batch_size,
        "seed": cfg.seed,
        "time_cap_s": 0.0,
        "val_pairs": 20_000,
        "test_pairs": 20_000,
    }
    runs: list[tuple[str, Any]] = []
    for depth in cfg.depths:
        for pretrain in (True, False):
            runs.append(
                (
                    f"{depth}x{cfg.width} {'pretrained' if pretrain else 'no pretraining'}",
                    preset_config("sda", "fast", hidden=(cfg.width,) * depth, pretrain=pretrain, **common),
                )
            )
    if cfg.include_shallow:
        runs.append(("shallow (Lee & Terzopoulos 2006)", preset_config("shallow", "fast", **common)))
    loaded: dict[str, Any] = {}
    curves: list[dict[str, Any]] = []
    for k, (label, train_cfg) in enumerate(runs):
        if train_cfg.pair_inputs not in loaded:
            loaded[train_cfg.pair_inputs] = load_data(data_url, train_cfg, verify=False)
        run_dir = work / f"run-{k}"
        run_dir.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        trainer = Trainer(loaded[train_cfg.pair_inputs], train_cfg, run_dir, data_url, progress=False)
        metrics = trainer.run()
        val = [math.sqrt(h["val_mse"]) for h in trainer.state.history if h["phase"] == "finetune"]
        curves.append(
            {
                "label": label,
                "depth": len(train_cfg.hidden),
                "pretrained": train_cfg.pretrain,
                "arch": train_cfg.arch,
                "val_rmse_per_epoch": val,
                "test_rmse": metrics["test_rmse"],
                "test_rmse_level_shoulders": metrics["test_rmse_level_shoulders"],
                "test_rmse_tilted_shoulders": metrics["test_rmse_tilted_shoulders"],
                "wall_s": time.perf_counter() - t0,
            }
        )
        log(
            f"  {label}: val RMSE {val[0]:.4f} -> {val[-1]:.4f}, test {metrics['test_rmse']:.4f} "
            f"(tilted {metrics['test_rmse_tilted_shoulders']:.4f}) in {time.perf_counter() - t0:.0f} s"
        )
    return {"config": cfg.__dict__, "curves": curves}


def paper_preset_timing(data_url: str, seconds_per_stage: float = 5.0, threads: int = 1) -> dict[str, Any]:
    """Seconds per 1M-pair epoch of the `paper` preset (SGD, batch 32) for each pretraining layer and for
    fine-tuning, measured for a few seconds each, and the projected length of the paper's full schedule."""
    import torch
    from torch import nn

    from neckhead.trainer.config import preset_config
    from neckhead.trainer.loop import load_data
    from neckhead.trainer.models import build_model, dae_stage

    torch.set_num_threads(threads)
    cfg = preset_config("sda", "paper", val_pairs=1000, test_pairs=1000)
    data = load_data(data_url, cfg, verify=False)
    model = build_model(cfg, data.n_in, data.n_out)
    rng = np.random.default_rng(0)
    x_all, y_all = data.train.sample(200_000, rng)
    x_t, y_t = torch.from_numpy(x_all), torch.from_numpy(y_all)

    def rate(step: Callable[[torch.Tensor, torch.Tensor], None]) -> float:
        n, t0, k = 0, time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds_per_stage:
            start = (k * cfg.batch_size) % (len(x_t) - cfg.batch_size)
            step(x_t[start : start + cfg.batch_size], y_t[start : start + cfg.batch_size])
            n += cfg.batch_size
            k += 1
        return n / (time.perf_counter() - t0)

    per_epoch: dict[str, float] = {}
    for layer in range(len(cfg.hidden)):
        stage = dae_stage(model, layer, cfg.masking_noise)
        opt = torch.optim.SGD(stage.parameters(), lr=cfg.pretrain_lr)

        def pre(
            x: torch.Tensor, _y: torch.Tensor, stage: nn.Module = stage, opt: Any = opt, layer: int = layer
        ) -> None:
            with torch.no_grad():
                h = model.encode(x, layer)
            loss = nn.functional.mse_loss(stage(h), h)
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()

        per_epoch[f"pretrain_layer_{layer + 1}_s"] = cfg.pairs_per_epoch / rate(pre)
    opt = torch.optim.SGD(model.parameters(), lr=cfg.finetune_lr)

    def fine(x: torch.Tensor, y: torch.Tensor) -> None:
        loss = nn.functional.mse_loss(model(x), y)
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()

    per_epoch["finetune_s"] = cfg.pairs_per_epoch / rate(fine)
    pretrain_total = cfg.pretrain_epochs_per_layer * sum(v for k, v in per_epoch.items() if k.startswith("pretrain"))
    return {
        "threads": threads,
        "batch_size": cfg.batch_size,
        "pairs_per_epoch": cfg.pairs_per_epoch,
        "seconds_per_epoch": per_epoch,
        "pretraining_projected_h": pretrain_total / 3600,
        "finetune_hours_per_100_epochs": 100 * per_epoch["finetune_s"] / 3600,
    }
