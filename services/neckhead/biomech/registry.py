"""Registered models: the built-in neck72 and the third-party neck6d reference (bring-your-own-model proof).

Each entry declares its range (`ModelRange`): the head directions its IK and static optimization can hold, the
grid fitted to them and the factor that shrinks the scenario library into them. Everything model-specific lives
here; the grid, the trainer, the aggregation, the benches and the services read the range through
`model_range(model)` (docs/model.md, "Bring your own model").

neck6d lives in the project's shared material, never in the repo: its path comes from
`NECKHEAD_NECK6D_MJCF`, else `../shared/reference-models/neck6d/neck6d.xml` beside the checkout.

The environment is read in one place, `CoreSettings.from_env` (a frozen dataclass: the model core may not import
pydantic; the services' settings are pydantic-settings classes).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from neckhead.biomech import names
from neckhead.biomech.model import ModelError, NeckModel, builtin_model, load_mjcf

_REPO_ROOT = Path(__file__).resolve().parents[3]

NECK6D_HEAD_BODY: Final = "skull"
NECK6D_BASE_BODY: Final = "spine"
"""neck6d's head and base bodies, as its MJCF names them."""


@dataclass(frozen=True)
class CoreSettings:
    """The model core's settings, from `NECKHEAD_*` environment variables.

    neck6d_mjcf: NECKHEAD_NECK6D_MJCF, the neck6d MJCF file (unset or empty: the shared material's copy).
    """

    neck6d_mjcf: Path | None = None

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> CoreSettings:
        env = os.environ if environ is None else environ
        mjcf = env.get("NECKHEAD_NECK6D_MJCF")
        return cls(neck6d_mjcf=Path(mjcf) if mjcf else None)


def neck6d_path(settings: CoreSettings | None = None) -> Path:
    """Where neck6d's MJCF is: `settings` (default: read from the environment now), else the shared material."""
    configured = (settings if settings is not None else CoreSettings.from_env()).neck6d_mjcf
    return configured or _REPO_ROOT.parent / "shared" / "reference-models" / "neck6d" / "neck6d.xml"


@dataclass(frozen=True)
class ModelRange:
    """What a model can hold, so that every stage fits it (docs/model.md, "Bring your own model").

    head_deg: head yaw and pitch relative to the shoulder base that the closed loop may ask for (it clamps its
    desired direction there); the grid covers it. shoulders_deg: the shoulder pitch and roll its grid covers.
    grid: the datagen grid fitted to that range (a name of `neckhead.data.grid.GRIDS` or an inline spec).
    scenario_factor: the library's scenarios (doll directions within ±42° of the base, shoulders within ±25°) are
    scaled by this about the model's own eye midpoint, so that they stay inside head_deg with margin.
    why: how the range was found (shown by `neckhead model info` and in the docs).
    """

    head_deg: float
    shoulders_deg: float
    grid: str
    scenario_factor: float = 1.0
    why: str = ""

    def __post_init__(self) -> None:
        if not 0.0 < self.head_deg <= 90.0 or not 0.0 <= self.shoulders_deg <= 45.0:
            raise ModelError(f"model range: head_deg in (0, 90] and shoulders_deg in [0, 45], got {self}")
        if not 0.0 < self.scenario_factor <= 1.0:
            raise ModelError(f"model range: scenario_factor must be in (0, 1], got {self.scenario_factor}")

    def to_dict(self) -> dict[str, float | str]:
        return {
            "head_deg": self.head_deg,
            "shoulders_deg": self.shoulders_deg,
            "grid": self.grid,
            "scenario_factor": self.scenario_factor,
            "why": self.why,
        }


DEFAULT_RANGE: Final = ModelRange(
    50.0, 25.0, "paper", 1.0, "the paper's grid: head ±50° relative to the shoulders, shoulders ±25°"
)
"""neck72's range, and the assumption for an unregistered model (the library as it is)."""


@dataclass(frozen=True)
class RegisteredModel:
    name: str
    description: str
    load: Callable[[], NeckModel]
    head_body: str
    base_body: str
    range: ModelRange = DEFAULT_RANGE
    path: Callable[[], Path] | None = None
    """Where a third-party model's MJCF is (None: built in), so that `--mjcf FILE` finds its entry."""


REGISTRY: dict[str, RegisteredModel] = {
    "neck72": RegisteredModel(
        "neck72",
        "built-in 72-muscle, 8-ball-joint neck-head from the anatomy table",
        builtin_model,
        names.HEAD_BODY,
        names.BASE_BODY,
    ),
    "neck6d": RegisteredModel(
        "neck6d",
        "HYOID 1.2 (Mortensen 2018) via MyoConverter, 6 independent DOFs",
        lambda: load_mjcf(neck6d_path(), NECK6D_HEAD_BODY, NECK6D_BASE_BODY),
        NECK6D_HEAD_BODY,
        NECK6D_BASE_BODY,
        range=ModelRange(
            head_deg=25.0,
            shoulders_deg=15.0,
            grid="head=-25:25:1,shoulders=-15:15:2.5,shard=51",
            scenario_factor=0.55,
            why=(
                "a search over head yaw/pitch at shoulder tilts up to ±35°: the IK reaches yaw ±27° (C2-T1 yaw, "
                "the coupled yaw2 coordinate, at its ±1.7° limit) and pitch -35° (pitch2 at its lower limit) to "
                "beyond +48°; the static optimization held every reachable pose at every tilt (0 infeasible of "
                "170,100, peak activation 0.78), so the range is kinematic: ±25° keeps 2° from the yaw limit; "
                "shoulders ±15° leave room for the doll at eye level on tilted shoulders; scenarios ×0.55 "
                "(library ±42° → ±23°, its 40° steps → 22°, its ±25° tilts → ±13.75°)"
            ),
        ),
        path=neck6d_path,
    ),
}


def registered_for(model: NeckModel) -> RegisteredModel | None:
    """The entry a loaded model came from: the built-in one, or the one whose MJCF is the model's source file."""
    for entry in REGISTRY.values():
        if entry.path is None:
            if model.source == "builtin" and entry.name == model.name:
                return entry
        elif model.source != "builtin" and Path(model.source).resolve() == entry.path().resolve():
            return entry
    return None


def model_range(model: NeckModel) -> ModelRange:
    """The model's declared range; DEFAULT_RANGE (the paper's) for a model no entry declares."""
    entry = registered_for(model)
    return entry.range if entry is not None else DEFAULT_RANGE


def load_registered(name: str) -> NeckModel:
    if name not in REGISTRY:
        raise ModelError(f"unknown model {name!r}; registered: {', '.join(REGISTRY)}")
    return REGISTRY[name].load()
