"""A small trained model in a registry, in seconds: the tiny grid (1,089 poses) solved serially and small networks
trained on it, registered. The one way the benches that need a served model (`bench stack`) and the tests (through
their fixtures: the stack, e2e, S3 and inference tests) make one, so they all serve the same kind of model.

A demo model, not an accurate one: 48x48 hidden units, a few thousand pairs an epoch, four fine-tuning epochs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from neckhead.data.grid import GridSpec

TINY_TRAINING: dict[str, Any] = {
    "hidden": (48, 48),
    "pairs_per_epoch": 8192,
    "batch_size": 256,
    "pretrain_epochs_per_layer": 1,
    "finetune_max_epochs": 4,
    "finetune_lr": 1e-2,
    "val_pairs": 2000,
    "test_pairs": 2000,
    "threads": 1,
}
"""The `fast` preset cut down to a few seconds of CPU (overrides of `preset_config`)."""

SMOKE_TRAINING: dict[str, Any] = {
    "pairs_per_epoch": 4096,
    "batch_size": 256,
    "pretrain_epochs_per_layer": 1,
    "finetune_max_epochs": 2,
    "val_pairs": 1000,
    "test_pairs": 1000,
    "threads": 1,
    "time_cap_s": 0.0,
    "device": "cpu",
}
"""Two short epochs of the `fast` preset with its own network (400x5 for the SdA): a model that runs and costs what
a real one costs per inference, not one that holds the head; tests set their own `hidden`."""

DEFAULT_MODELS: Mapping[str, str] = {"sda-tiny": "sda"}
"""Registry name -> architecture."""


@dataclass(frozen=True)
class TinyModels:
    registry: str
    """Where the models were registered (a directory, or an fsspec URL such as s3://bucket/models)."""
    data: Path
    """The tiny dataset they were trained on."""
    runs: dict[str, Path]
    """Registry name -> its training run (model.onnx + model.json)."""


def _complete(data: Path) -> bool:
    try:
        return bool(json.loads((data / "manifest.json").read_text()).get("status") == "complete")
    except (OSError, ValueError, AttributeError):
        return False


def tiny_dataset(data: Path, grid: GridSpec | None = None) -> Path:
    """The tiny grid (or `grid`) solved serially into `data` (kept when it is complete already)."""
    from neckhead.biomech.model import builtin_model
    from neckhead.biomech.statics import StaticsSettings
    from neckhead.data.grid import GRIDS
    from neckhead.data.storage import Storage
    from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run

    if _complete(data):
        return data
    model = builtin_model()
    storage = Storage(str(data))
    manifest, _ = prepare_output(
        storage, JobSpec(grid or GRIDS["tiny"], ModelRef.of(model, None, None, None), StaticsSettings()), model
    )
    serial_run(storage, manifest, model)
    return data


def train_tiny(
    data: Path, run_dir: Path, arch: str = "sda", *, recipe: Mapping[str, Any] = TINY_TRAINING, **overrides: Any
) -> Path:
    """One small network on `data` (`recipe`, TINY_TRAINING or SMOKE_TRAINING, with `overrides`); its run
    directory."""
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    cfg = preset_config(arch, "fast", **{**recipe, **overrides})  # type: ignore[arg-type]
    return Path(train_run(str(data), run_dir, cfg, progress=False, verify_data=False).run_dir)


def tiny_registry(
    base: Path,
    models: Mapping[str, str] = DEFAULT_MODELS,
    *,
    registry: Path | str | None = None,
    data: Path | None = None,
    **overrides: Any,
) -> TinyModels:
    """Train `models` (name -> arch) on the tiny dataset and register each under its name in `registry` (default
    BASE/registry). The dataset goes to `data` (default BASE/data, reused when complete), the runs to BASE/runs."""
    from neckhead.modelcard.registry import Registry

    data = tiny_dataset(data if data is not None else base / "data")
    where = registry if registry is not None else base / "registry"
    reg = Registry(where)
    runs = {}
    for name, arch in models.items():
        runs[name] = train_tiny(data, base / "runs" / name, arch, **overrides)
        reg.register(runs[name], name)
    return TinyModels(str(where), data, runs)
