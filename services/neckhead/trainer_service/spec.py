"""A run request: what a train worker needs to run one training run, checked before it is sent. Torch-free.

The config is a TrainConfig's fields: a full config (as `neckhead train --submit` builds it) or an arch, a preset
and any fields to override in it; the worker expands it with `preset_config(arch, preset, **fields)`, which gives
the same config for a full one. `TrainConfigFields` mirrors TrainConfig's fields and checks (a unit test keeps
them equal) so the console, which may not import the trainer, refuses a bad config before anything is sent.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Self, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from neckhead.errors import NeckheadError

RUN_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class RunSpecError(NeckheadError, ValueError):
    """A run request that cannot be sent: its message names the field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class TrainConfigFields(BaseModel):
    """TrainConfig's fields, each optional (unset: the preset's value), with TrainConfig's own checks."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    arch: Literal["sda", "shallow", "mlp", "state"] = "sda"
    preset: Literal["paper", "fast"] = "fast"
    hidden: list[int] | None = Field(None, min_length=1)
    activation: Literal["sigmoid", "silu"] | None = None
    pretrain: bool | None = None
    masking_noise: float | None = Field(None, ge=0.0, lt=1.0)
    pretrain_epochs_per_layer: int | None = Field(None, ge=0)
    pretrain_lr: float | None = Field(None, gt=0)
    finetune_lr: float | None = Field(None, gt=0)
    optimizer: Literal["sgd", "adam"] | None = None
    batch_size: int | None = Field(None, gt=0)
    pairs_per_epoch: int | None = Field(None, gt=0)
    finetune_max_epochs: int | None = Field(None, ge=1)
    early_stop_rel_improvement: float | None = Field(None, ge=0)
    early_stop_patience: int | None = Field(None, ge=1)
    lr_decay_on_plateau: float | None = Field(None, gt=0, le=1.0)
    val_pairs: int | None = Field(None, gt=0)
    test_pairs: int | None = Field(None, gt=0)
    max_error_deg: float | None = Field(None, gt=0, le=180.0)
    seed: int | None = Field(None, ge=0)
    threads: int | None = Field(None, ge=0)
    device: Literal["auto", "cpu", "cuda"] | None = None
    time_cap_s: float | None = Field(None, ge=0)
    extra: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _cross_checks(self) -> Self:
        if self.hidden is not None and any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden layer sizes must be positive, got {self.hidden}")
        if self.pretrain and self.arch != "sda":
            raise ValueError("only the sda arch is pretrained (pretrain: true needs arch sda)")
        return self

    def to_request(self) -> dict[str, Any]:
        """The fields that were set (plus arch and preset): what the worker expands with the preset."""
        return {"arch": self.arch, "preset": self.preset, **self.model_dump(exclude_unset=True, exclude_none=True)}


_Fields = TypeVar("_Fields", bound=BaseModel)


def _validated(model: type[_Fields], fields: Any, field: str, what: str) -> _Fields:
    """`fields` (a JSON object: `what` if it is not one) checked by `model`, or RunSpecError naming the first bad
    one as `field.<name>`, in pydantic's words without its "Value error, " prefix."""
    if not isinstance(fields, dict):
        raise RunSpecError(field, what)
    try:
        return model.model_validate(fields)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        message = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        raise RunSpecError(f"{field}.{where}" if where else field, message) from exc


def check_config(config: Any) -> dict[str, Any]:
    """A config as a request carries it, or RunSpecError naming the first bad field (`config.<name>`)."""
    return _validated(TrainConfigFields, config, "config", "must be an object of TrainConfig fields").to_request()


class ModelFields(BaseModel):
    """The neck model the rollouts run (None: the built-in neck72); the MJCF path is on the workers' machine."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mjcf: str = Field(min_length=1)
    head_body: str = Field(min_length=1)
    base_body: str = Field(min_length=1)


class AggregateFields(BaseModel):
    """AggregateSettings' fields a request may set, with its checks (the console may not import control)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    rounds: int = Field(2, ge=1, le=50)
    scenarios_per_round: int = Field(8, ge=1, le=999)
    scenario_duration_s: float = Field(12.0, ge=1.0, le=600.0)
    max_tilt_deg: float = Field(25.0, ge=0.0, le=90.0)
    epochs: int = Field(6, ge=1)
    lr: float = Field(5e-4, gt=0.0, lt=1.0)
    static_fraction: float = Field(0.5, ge=0.0, lt=1.0)
    seed: int = Field(0, ge=0)
    heldout_scenarios: int = Field(1, ge=0)
    range_factor: float = Field(1.0, gt=0.0, le=1.0)
    wagon: bool = False
    """The random scenarios move the wagon too (`random_scenario(..., wagon=True)`: base translation paths)."""
    edge_tilts: bool = False
    """Half of the random fixed tilts on the range's edge (`random_scenario(..., edge_tilts=True)`)."""
    tones: tuple[Annotated[float, Field(ge=0.0, le=1.0)], ...] = ()
    """A tone network's scenario j holds tones[j % len] throughout (empty: a random tone path)."""
    pushes_per_scenario: int = Field(0, ge=0)
    """Random pushes on the skull per rollout (AggregateSettings checks the room the duration leaves)."""
    push_impulse_ns: tuple[float, float] = (1.0, 3.0)
    """The pushes' impulse range in N·s (0 < lo <= hi <= 10)."""
    push_forward_share: float = Field(0.0, ge=0.0, le=1.0)
    """The share of pushes that are forward ones (on the back of the head; the rest uniform in direction)."""
    push_state_weight: float = Field(1.0, ge=1.0, le=100.0)
    """The fine-tune draws each push's transient states (its first 0.1 s) this many times as often."""
    model: ModelFields | None = None

    @model_validator(mode="after")
    def _seed_room(self) -> Self:
        if self.scenarios_per_round + self.heldout_scenarios > 1000:
            raise ValueError("scenarios_per_round + heldout_scenarios must be at most 1000")
        lo, hi = self.push_impulse_ns
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi <= 10.0):
            raise ValueError(
                f"push_impulse_ns must be (lo, hi) with 0 < lo <= hi <= 10 N·s, got {self.push_impulse_ns}"
            )
        return self


def check_aggregate(fields: Any) -> dict[str, Any]:
    """An aggregation request's fields (all of them, defaults filled in), or RunSpecError naming the first bad one
    (`aggregate.<name>`)."""
    return _validated(AggregateFields, fields, "aggregate", "must be an object of aggregation settings").model_dump()


def check_run_id(run_id: str, field: str = "id") -> str:
    if not isinstance(run_id, str) or RUN_ID_RE.fullmatch(run_id) is None:
        raise RunSpecError(
            field, f"invalid run id {run_id!r}: 1 to 64 of A-Z a-z 0-9 . _ -, starting with a letter or digit"
        )
    return run_id


@dataclass(frozen=True)
class RunRequest:
    """One run: the run directory (in shared storage; its name is the run id), the dataset, the config, and
    optionally the aggregation rounds that follow training."""

    run_dir: str
    data: str
    config: dict[str, Any]
    verify_data: bool = True
    register_dir: str | None = None
    register_name: str | None = None
    aggregate: dict[str, Any] | None = None
    """AggregateFields (checked by `check_aggregate`): after training (or on an already trained run) the run goes on
    with this many DAgger rounds (RUN/aggregate/round-k, RUN/aggregated); the registry gets the aggregated model."""

    @property
    def run_id(self) -> str:
        return Path(self.run_dir).name

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunRequest:
        try:
            return cls(**d)
        except TypeError as exc:
            raise RunSpecError("request", f"not a run request: {exc}") from exc
