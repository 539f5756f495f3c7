"""`neckhead up`'s own settings: the small model it trains first when the registry is empty (NECKHEAD_UP_BOOTSTRAP_*).

The defaults make a demo model in about a minute on two cores; a test makes it smaller still (the tiny grid, a cap
of seconds). Validated before anything starts, as every setting of the stack.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class BootstrapSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_UP_BOOTSTRAP_", extra="ignore", frozen=True)

    grid: str = "tiny"
    """The grid the farm solves for the bootstrap model (a name, a grid file or an inline spec)."""
    demo_data: Path = Path("out/demo-data")
    """A complete dataset here (what `make demo` leaves) is used instead of solving the grid."""
    name: str = "sda-fast"
    """The registry name of the bootstrap model."""
    time_cap_min: float = Field(3.0, gt=0)
    """Training stops after this long, then evaluates, exports and registers what it has."""
    pairs_per_epoch: int = Field(8192, ge=1)
    batch_size: int = Field(256, ge=1)
    pretrain_epochs_per_layer: int = Field(1, ge=0)
    finetune_max_epochs: int = Field(4, ge=1)

    @field_validator("grid")
    @classmethod
    def _known_grid(cls, value: str) -> str:
        from neckhead.data.grid import parse_grid

        try:
            parse_grid(value)
        except (ValueError, KeyError, OSError) as exc:
            raise ValueError(f"not a grid: {exc}") from exc
        return value

    @field_validator("name")
    @classmethod
    def _registry_name(cls, value: str) -> str:
        from neckhead.modelcard.registry import RegistryError, check_name

        try:
            return check_name(value)
        except RegistryError as exc:
            raise ValueError(str(exc)) from exc

    def train_flags(self) -> list[str]:
        """`neckhead train` flags of the bootstrap run: the fast preset's SdA on this schedule."""
        return [
            "--arch",
            "sda",
            "--preset",
            "fast",
            "--pairs-per-epoch",
            str(self.pairs_per_epoch),
            "--batch-size",
            str(self.batch_size),
            "--pretrain-epochs-per-layer",
            str(self.pretrain_epochs_per_layer),
            "--finetune-max-epochs",
            str(self.finetune_max_epochs),
            "--time-cap-min",
            f"{self.time_cap_min:g}",
        ]


MAX_INFERENCE_REPLICAS = 8


class UpSettings(BaseSettings):
    """`neckhead up`'s stack shape (NECKHEAD_UP_*), checked before anything starts."""

    model_config = SettingsConfigDict(env_prefix="NECKHEAD_UP_", extra="ignore", frozen=True)

    inference_replicas: int = 2
    """Inference API processes behind one nginx upstream: with 2, a crashed one costs no request (k8s runs 2 too)."""

    @field_validator("inference_replicas")
    @classmethod
    def _replicas(cls, value: int) -> int:
        if not 1 <= value <= MAX_INFERENCE_REPLICAS:
            raise ValueError(f"NECKHEAD_UP_INFERENCE_REPLICAS: need 1 to {MAX_INFERENCE_REPLICAS}, got {value}")
        return value
