"""Registered models: the built-in neck72 and the third-party neck6d reference (bring-your-own-model proof).

Each entry declares its range (`ModelRange`): the head directions its IK and static optimization can hold, the
grid fitted to them and the factor that shrinks the scenario library into them. Everything model-specific lives
here; the grid, the trainer, the aggregation, the benches and the services read the range through
`model_range(model)` (docs/model.md, "Bring your own model"). An entry may also name the layer (deep,
intermediate, superficial) of each of its muscles: `muscle_layers(model)` gives them (from the anatomy table for the
built-in model), checked when the model loads so that every muscle is in exactly one layer.

neck6d lives in the project's shared material, never in the repo: its path comes from
`NECKHEAD_NECK6D_MJCF`, else `../shared/reference-models/neck6d/neck6d.xml` beside the checkout.

The environment is read in one place, `CoreSettings.from_env` (a frozen dataclass: the model core may not import
pydantic; the services' settings are pydantic-settings classes).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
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


MuscleLayers = Mapping[str, tuple[str, ...]]
"""A layer name (one of `names.LAYERS`) -> the muscles (actuator names) in it."""


def both_sides(*muscles: str, left_suffix: str = "_L") -> tuple[str, ...]:
    """Each muscle name as the file spells its right side (bare) and its left side (`left_suffix`), in that order."""
    return tuple(name for base in muscles for name in (base, f"{base}{left_suffix}"))


NECK6D_LAYERS: Final[MuscleLayers] = {
    # Where neck72 has the muscle, its layer in neck72's anatomy table (biomech/anatomy/neck72.toml); the rest by
    # their depth from the skin in Gray's Anatomy (41st ed., the neck and the back's cervical muscles) and Moore's
    # Clinically Oriented Anatomy (the suprahyoid and infrahyoid muscles in two layers).
    "superficial": both_sides(
        "stern_mast",  # sternocleidomastoid, sternal head
        "cleid_mast",  # sternocleidomastoid, clavicular head
        "cleid_occ",  # cleido-occipital (the clavicular head's occipital part)
        "trap_cl",  # trapezius, descending (clavicular) part
        "trap_acr",  # trapezius, acromial part
        "splen_cap_sklc6",  # splenius capitis (neck72: superficial)
        "splen_cap_sklthx",
        "levator_scap",  # levator scapulae (neck72: superficial)
        "digastric_ant",  # suprahyoid, superficial layer (digastric, stylohyoid)
        "digastric_post",
        "Stylohyoid_Lat",
        "Stylohyoid_Med",
        "Sterno_hyoid",  # infrahyoid, superficial layer (sternohyoid, omohyoid)
        "Omo_hyoid",
    ),
    "intermediate": both_sides(
        "splen_cerv_c3thx",  # splenius cervicis (neck72: intermediate)
        "semi_cap_sklc5",  # semispinalis capitis (neck72: intermediate)
        "semi_cap_sklthx",
        "semi_cerv_c3thx",  # semispinalis cervicis: under the capitis, over multifidus
        "longissi_cap_sklc6",  # longissimus capitis (neck72: intermediate)
        "longissi_cerv_c4thx",  # longissimus cervicis (erector spinae, beside it)
        "iliocost_cerv_c5rib",  # iliocostalis cervicis (erector spinae)
        "scalenus_ant",  # scalenes (neck72: intermediate)
        "scalenus_med",
        "scalenus_post",
        "long_cap_sklc4",  # longus capitis (neck72: intermediate)
        "Mylohyoid_Ant",  # suprahyoid, under the digastric: mylohyoid, then geniohyoid
        "Mylohyoid_Post",
        "Geniohyoid",
        "SternoThyroid",  # infrahyoid, deep layer (under sternohyoid)
    ),
    "deep": both_sides(
        "long_col_c1thx",  # longus colli on the vertebral bodies (neck72: deep)
        "long_col_c1c5",
        "long_col_c5thx",
        "rectcap_post_maj",  # suboccipital muscles (neck72: deep)
        "rectcap_post_min",
        "obl_cap_sup",
        "obl_cap_inf",
    ),
}
"""neck6d's 72 muscles (HYOID 1.2's 36 per side) by layer: 28 superficial, 30 intermediate, 14 deep."""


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
    layers: MuscleLayers = field(default_factory=dict)
    """Each muscle's layer, for a model without an anatomy table (empty: none named); checked on load."""


def check_layers(model: NeckModel, layers: MuscleLayers) -> dict[str, str]:
    """Muscle name -> layer, in the model's muscle order; ModelError unless every layer is one of `names.LAYERS`,
    every listed name is a muscle of the model and every muscle is in exactly one layer."""
    unknown = sorted(set(layers) - set(names.LAYERS))
    if unknown:
        raise ModelError(f"model {model.name!r}: unknown muscle layers {unknown}; layers are {list(names.LAYERS)}")
    muscles = set(model.muscle_names)
    of: dict[str, list[str]] = {}
    for layer, members in layers.items():
        for name in members:
            of.setdefault(name, []).append(layer)
    strangers = sorted(set(of) - muscles)
    if strangers:
        raise ModelError(f"model {model.name!r}: muscle layers name muscles it does not have: {strangers}")
    twice = sorted(f"{name} ({', '.join(ls)})" for name, ls in of.items() if len(ls) > 1)
    if twice:
        raise ModelError(f"model {model.name!r}: muscles in more than one layer: {twice}")
    missing = [name for name in model.muscle_names if name not in of]
    if missing:
        raise ModelError(f"model {model.name!r}: muscles in no layer: {missing}")
    return {name: of[name][0] for name in model.muscle_names}


def _with_layers(load: Callable[[], NeckModel], layers: MuscleLayers) -> Callable[[], NeckModel]:
    """`load`, then the layer check (a model whose muscles the entry's layers do not cover exactly is refused)."""

    def checked() -> NeckModel:
        model = load()
        check_layers(model, layers)
        return model

    return checked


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
        _with_layers(lambda: load_mjcf(neck6d_path(), NECK6D_HEAD_BODY, NECK6D_BASE_BODY), NECK6D_LAYERS),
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
        layers=NECK6D_LAYERS,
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


def muscle_layers(model: NeckModel) -> dict[str, str]:
    """Muscle name -> layer: the anatomy table's (built-in model), else its registry entry's (checked), else {}."""
    if model.anatomy is not None:
        return {mus.name: mus.layer for mus in model.anatomy.muscles}
    entry = registered_for(model)
    return check_layers(model, entry.layers) if entry is not None and entry.layers else {}


def layer_counts(model: NeckModel) -> dict[str, int]:
    """Muscles per layer in `names.LAYERS` order, the layers with none left out ({} for a model with none named)."""
    layers = list(muscle_layers(model).values())
    return {layer: layers.count(layer) for layer in names.LAYERS if layer in layers}


def load_registered(name: str) -> NeckModel:
    if name not in REGISTRY:
        raise ModelError(f"unknown model {name!r}; registered: {', '.join(REGISTRY)}")
    return REGISTRY[name].load()
