"""The anatomy table (`anatomy/neck72.toml`) as typed, validated data.

The table is the single source of the built-in model: bodies, joints, eyes and muscles, each row with its
source. Muscle rows describe the right side; `Anatomy.muscles` expands every row into its right and left
twin (mirrored y -> -y), in the order of `names.MUSCLES`.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from neckhead.biomech import names
from neckhead.errors import NeckheadError

Vec3 = tuple[float, float, float]


class AnatomyError(NeckheadError, ValueError):
    """The anatomy table is malformed or inconsistent."""


@dataclass(frozen=True)
class Body:
    name: str
    parent: str
    mass_kg: float
    com_m: Vec3
    inertia_kgm2: Vec3
    source: str
    mocap: bool = False


@dataclass(frozen=True)
class IkFraction:
    """Share of the head's rotation vector (per base axis) that this level takes."""

    roll: float
    pitch: float
    yaw: float


@dataclass(frozen=True)
class Joint:
    name: str
    body: str
    centre_m: Vec3
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    armature_kgm2: float
    limit_deg: float
    ik_fraction: IkFraction
    source: str


@dataclass(frozen=True)
class Eye:
    name: str
    centre_m: Vec3
    radius_m: float
    mass_kg: float
    yaw_range_deg: tuple[float, float]
    pitch_range_deg: tuple[float, float]
    source: str


@dataclass(frozen=True)
class PathPoint:
    body: str
    pos_m: Vec3


@dataclass(frozen=True)
class Muscle:
    name: str
    label: str
    layer: str
    path: tuple[PathPoint, ...]
    """Origin, via points, insertion; in the neutral world frame."""
    max_force_n: float
    optimal_fiber_length_m: float
    tendon_slack_length_m: float
    source: str
    level: str | None = None

    def mirrored(self, name: str) -> Muscle:
        """The same muscle on the other side (y negated), every other field kept."""
        path = tuple(PathPoint(p.body, (p.pos_m[0], -p.pos_m[1], p.pos_m[2])) for p in self.path)
        return replace(self, name=name, path=path)


@dataclass(frozen=True)
class HeadRange:
    yaw_deg: float
    pitch_down_deg: float
    pitch_up_deg: float


@dataclass(frozen=True)
class Anatomy:
    name: str
    version: str
    gravity_m_s2: Vec3
    activation_time_constants_s: tuple[float, float]
    muscle_operating_range: tuple[float, float]
    head_range: HeadRange
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    eyes: tuple[Eye, ...]
    muscles: tuple[Muscle, ...]

    def body(self, name: str) -> Body:
        return next(b for b in self.bodies if b.name == name)

    def joint_of(self, body: str) -> Joint | None:
        return next((j for j in self.joints if j.body == body), None)

    def digest(self) -> str:
        """Anatomy hash: sha256 of the canonical content, so any change to the anatomy changes it."""
        blob = json.dumps(asdict(self), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise AnatomyError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _nonnegative(value: Any, where: str) -> float:
    number = _number(value, where)
    if number < 0:
        raise AnatomyError(f"{where}: must be >= 0, got {value!r}")
    return number


def _vec3(value: Any, where: str) -> Vec3:
    if not (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in value)
    ):
        raise AnatomyError(f"{where}: expected 3 finite numbers, got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _pair(value: Any, where: str) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2 and value[0] < value[1]):
        raise AnatomyError(f"{where}: expected [low, high] with low < high, got {value!r}")
    return (float(value[0]), float(value[1]))


def _positive(value: Any, where: str) -> float:
    if not isinstance(value, int | float) or not math.isfinite(value) or not value > 0:
        raise AnatomyError(f"{where}: expected a positive finite number, got {value!r}")
    return float(value)


def _ik_fraction(row: dict[str, Any]) -> IkFraction:
    frac = row["ik_fraction"]
    return IkFraction(
        *(_nonnegative(frac[axis], f"joint {row['name']} ik_fraction.{axis}") for axis in ("roll", "pitch", "yaw"))
    )


def _muscle_rows(rows: list[dict[str, Any]]) -> tuple[Muscle, ...]:
    muscles: list[Muscle] = []
    for row in rows:
        where = f"muscle {row.get('name', '?')!r}"
        for key in (
            "name",
            "label",
            "layer",
            "origin_body",
            "origin_pos_m",
            "insertion_body",
            "insertion_pos_m",
            "max_force_n",
            "optimal_fiber_length_m",
            "tendon_slack_length_m",
            "source",
        ):
            if key not in row:
                raise AnatomyError(f"{where}: missing field {key!r}")
        if row["layer"] not in names.LAYERS:
            raise AnatomyError(f"{where}: layer {row['layer']!r} is not one of {names.LAYERS}")
        path = (
            PathPoint(row["origin_body"], _vec3(row["origin_pos_m"], f"{where} origin_pos_m")),
            *(PathPoint(v["body"], _vec3(v["pos_m"], f"{where} via")) for v in row.get("via", [])),
            PathPoint(row["insertion_body"], _vec3(row["insertion_pos_m"], f"{where} insertion_pos_m")),
        )
        right = Muscle(
            row["name"] + "_r",
            row["label"],
            row["layer"],
            path,
            _positive(row["max_force_n"], f"{where} max_force_n"),
            _positive(row["optimal_fiber_length_m"], f"{where} optimal_fiber_length_m"),
            _positive(row["tendon_slack_length_m"], f"{where} tendon_slack_length_m"),
            row["source"],
            row.get("level"),
        )
        if any(p.pos_m[1] > 1e-9 for p in path):
            raise AnatomyError(f"{where}: rows describe the right side (y <= 0); a point has y > 0")
        muscles += [right, right.mirrored(row["name"] + "_l")]
    return tuple(muscles)


def parse_anatomy(data: dict[str, Any]) -> Anatomy:
    """Validate a parsed table and build the typed anatomy; errors name the row and field."""
    try:
        meta = data["meta"]
        bodies = tuple(
            Body(
                b["name"],
                b["parent"],
                _positive(b["mass_kg"], f"body {b['name']} mass_kg"),
                _vec3(b["com_m"], f"body {b['name']} com_m"),
                _vec3(b["inertia_kgm2"], f"body {b['name']} inertia"),
                b["source"],
                bool(b.get("mocap", False)),
            )
            for b in data["body"]
        )
        joints = tuple(
            Joint(
                j["name"],
                j["body"],
                _vec3(j["centre_m"], f"joint {j['name']} centre_m"),
                _nonnegative(j["stiffness_nm_per_rad"], f"joint {j['name']} stiffness_nm_per_rad"),
                _nonnegative(j["damping_nms_per_rad"], f"joint {j['name']} damping_nms_per_rad"),
                _nonnegative(j["armature_kgm2"], f"joint {j['name']} armature_kgm2"),
                _positive(j["limit_deg"], f"joint {j['name']} limit_deg"),
                _ik_fraction(j),
                j["source"],
            )
            for j in data["joint"]
        )
        eyes = tuple(
            Eye(
                e["name"],
                _vec3(e["centre_m"], f"eye {e['name']}"),
                _positive(e["radius_m"], "eye radius_m"),
                _positive(e["mass_kg"], "eye mass_kg"),
                _pair(e["yaw_range_deg"], "eye yaw_range_deg"),
                _pair(e["pitch_range_deg"], "eye pitch_range_deg"),
                e["source"],
            )
            for e in data["eye"]
        )
        hr = meta["head_range_deg"]
        anatomy = Anatomy(
            name=meta["name"],
            version=meta["version"],
            gravity_m_s2=_vec3(meta["gravity_m_s2"], "meta gravity"),
            activation_time_constants_s=_pair(meta["muscle_activation_time_constants_s"], "meta time constants"),
            muscle_operating_range=_pair(meta["muscle_operating_range"], "meta muscle_operating_range"),
            head_range=HeadRange(
                _positive(hr["yaw"], "meta head_range_deg.yaw"),
                _positive(hr["pitch_down"], "meta head_range_deg.pitch_down"),
                _positive(hr["pitch_up"], "meta head_range_deg.pitch_up"),
            ),
            bodies=bodies,
            joints=joints,
            eyes=eyes,
            muscles=_muscle_rows(data["muscle"]),
        )
    except KeyError as exc:
        raise AnatomyError(f"anatomy table: missing field {exc}") from exc
    except TypeError as exc:
        raise AnatomyError(f"anatomy table: malformed row ({exc})") from exc
    _check_consistency(anatomy)
    return anatomy


def _check_consistency(anatomy: Anatomy) -> None:
    body_names = {b.name for b in anatomy.bodies}
    _check_tree(anatomy, body_names)
    _check_ik_fractions(anatomy)
    _check_muscle_paths(anatomy, body_names)
    if anatomy.name == names.MODEL_NAME:
        _check_neck72_muscles(anatomy)


def _check_tree(anatomy: Anatomy, body_names: set[str]) -> None:
    for b in anatomy.bodies:
        if b.parent != "world" and b.parent not in body_names:
            raise AnatomyError(f"body {b.name!r}: unknown parent {b.parent!r}")
    for j in anatomy.joints:
        if j.body not in body_names:
            raise AnatomyError(f"joint {j.name!r}: unknown body {j.body!r}")


def _check_ik_fractions(anatomy: Anatomy) -> None:
    for axis in ("roll", "pitch", "yaw"):
        total = sum(getattr(j.ik_fraction, axis) for j in anatomy.joints)
        if abs(total - 1.0) > 0.01:
            raise AnatomyError(f"joint ik_fraction.{axis} sums to {total:.4f}, expected 1")


def _check_muscle_paths(anatomy: Anatomy, body_names: set[str]) -> None:
    for m in anatomy.muscles:
        for p in m.path:
            if p.body not in body_names:
                raise AnatomyError(f"muscle {m.name!r}: unknown body {p.body!r}")


def _check_neck72_muscles(anatomy: Anatomy) -> None:
    """The built-in model's muscle rows must be exactly names.MUSCLES, in order, with the documented layer counts."""
    if tuple(m.name for m in anatomy.muscles) != names.MUSCLES:
        raise AnatomyError("muscle rows do not match names.MUSCLES (order or names)")
    counts = {layer: sum(m.layer == layer for m in anatomy.muscles) for layer in names.LAYERS}
    if counts != names.LAYER_COUNTS:
        raise AnatomyError(f"layer counts {counts} differ from {names.LAYER_COUNTS}")


def default_table_path() -> Path:
    return Path(str(resources.files("neckhead.biomech") / "anatomy" / "neck72.toml"))


def load_anatomy(path: Path | None = None) -> Anatomy:
    """Load and validate an anatomy table (the built-in neck72 when no path is given)."""
    table = path or default_table_path()
    try:
        data = tomllib.loads(table.read_text())
    except FileNotFoundError as exc:
        raise AnatomyError(f"anatomy table not found: {table}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise AnatomyError(f"anatomy table {table} is not valid TOML: {exc}") from exc
    return parse_anatomy(data)
