"""Registered models: the built-in neck72 and the third-party neck6d reference (bring-your-own-model proof).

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
class RegisteredModel:
    name: str
    description: str
    load: Callable[[], NeckModel]
    head_body: str
    base_body: str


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
    ),
}


def load_registered(name: str) -> NeckModel:
    if name not in REGISTRY:
        raise ModelError(f"unknown model {name!r}; registered: {', '.join(REGISTRY)}")
    return REGISTRY[name].load()
