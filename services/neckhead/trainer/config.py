"""Typed training configuration and the two presets; saved in every checkpoint and model card."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

from neckhead.errors import NeckheadError

Arch = Literal["sda", "shallow", "mlp", "state"]
Preset = Literal["paper", "fast"]
ARCHS: tuple[Arch, ...] = ("sda", "shallow", "mlp", "state")
PRESETS: tuple[Preset, ...] = ("paper", "fast")

PAIR_INPUTS = {"sda": "activations", "mlp": "activations", "state": "state", "shallow": "target"}


class ConfigError(NeckheadError, ValueError):
    """An invalid training configuration."""


@dataclass(frozen=True)
class TrainConfig:
    arch: Arch = "sda"
    preset: Preset = "fast"
    hidden: tuple[int, ...] = (400, 400, 400, 400, 400)
    activation: Literal["sigmoid", "silu"] = "sigmoid"
    pretrain: bool = True
    """Greedy layer-wise denoising-autoencoder pretraining (the SdA); off for the baselines."""
    masking_noise: float = 0.1
    pretrain_epochs_per_layer: int = 2
    pretrain_lr: float = 1e-3
    finetune_lr: float = 2e-3
    optimizer: Literal["sgd", "adam"] = "adam"
    batch_size: int = 256
    pairs_per_epoch: int = 1_000_000
    """An epoch is this many freshly sampled training pairs (the paper: a 1M-sample set)."""
    finetune_max_epochs: int = 40
    early_stop_rel_improvement: float = 5e-5
    """Stop when the validation loss improves by less than this fraction (paper: 0.005 %)."""
    early_stop_patience: int = 3
    lr_decay_on_plateau: float = 0.3
    val_pairs: int = 50_000
    test_pairs: int = 50_000
    max_error_deg: float = 40.0
    seed: int = 0
    threads: int = 0
    """torch CPU threads; 0 = one per core."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    time_cap_s: float = 0.0
    """Stop training (and still evaluate and export) after this long; 0 = no cap."""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ConfigError(f"unknown arch {self.arch!r}; choose {', '.join(ARCHS)}")
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; choose {', '.join(PRESETS)}")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ConfigError(f"hidden layer sizes must be positive, got {self.hidden}")
        for name in ("pretrain_lr", "finetune_lr", "pairs_per_epoch", "batch_size", "val_pairs", "test_pairs"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.masking_noise < 1.0:
            raise ConfigError(f"masking_noise must be in [0, 1), got {self.masking_noise}")
        if not 0.0 < self.max_error_deg <= 180.0:
            raise ConfigError(f"max_error_deg must be in (0, 180], got {self.max_error_deg}")
        if self.pretrain and self.arch != "sda":
            raise ConfigError("only the sda arch is pretrained")

    @property
    def pair_inputs(self) -> str:
        return PAIR_INPUTS[self.arch]

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        d = dict(d)
        d["hidden"] = tuple(d["hidden"])
        try:
            return cls(**d)
        except TypeError as exc:
            raise ConfigError(f"invalid training config: {exc}") from exc

    def with_overrides(self, **kwargs: Any) -> TrainConfig:
        return replace(self, **kwargs)


def preset_config(arch: Arch, preset: Preset, **overrides: Any) -> TrainConfig:
    """The paper's schedule exactly, or the fast one; per arch."""
    if arch not in ARCHS:
        raise ConfigError(f"unknown arch {arch!r}; choose {', '.join(ARCHS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose {', '.join(PRESETS)}")
    base: dict[str, Any] = {"arch": arch, "preset": preset}
    if arch == "shallow":
        base.update(hidden=(100, 100), pretrain=False)  # Lee & Terzopoulos 2006: two hidden sigmoid layers
    elif arch in ("mlp", "state"):
        base.update(pretrain=False, activation="silu")
    if preset == "fast":
        # Adam, large batches (a 2-core CPU runs 1024-pair batches ~2x faster per sample than 256), one epoch of
        # pretraining per layer, plateau LR decay, and a 17-minute cap on the training phases so the whole run
        # (load, verify, train, evaluate, export) stays within 20 minutes on the paper dataset.
        base.update(
            optimizer="adam",
            batch_size=1024,
            pretrain_lr=1e-3,
            finetune_lr=2e-3,
            pretrain_epochs_per_layer=1,
            finetune_max_epochs=30,
            early_stop_patience=3,
            lr_decay_on_plateau=0.3,
            time_cap_s=17 * 60.0,
        )
        if arch in ("mlp", "state"):
            # Unpretrained 5-layer SiLU networks diverge at 2e-3 with Adam (the loss stalls at the mean-output
            # error, 0.115 RMSE, and training slows 20x); 3e-4 learns.
            base.update(finetune_lr=3e-4)
    if preset == "paper":
        # Paper §3: 300 epochs per layer, SGD, learning rate 0.1, batch 32, then fine-tuning to early stop.
        base.update(
            optimizer="sgd",
            pretrain_lr=0.1,
            finetune_lr=0.1,
            batch_size=32,
            pretrain_epochs_per_layer=300,
            finetune_max_epochs=1000,
            early_stop_patience=1,
            lr_decay_on_plateau=1.0,
        )
    base.update(overrides)
    return TrainConfig(**base)
