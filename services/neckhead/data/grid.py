"""Pose grids (docs/architecture.md §3) and their deterministic split into shards.

A grid is four axes in degrees: head yaw and pitch relative to the shoulder base, shoulder pitch and roll. A
*head pose* is one (pitch, yaw) pair, numbered pitch-major; a *tilt* is one (shoulder pitch, roll) pair, numbered
pitch-major. Sample number = head_index * n_tilts + tilt_index. A shard is a contiguous run of head poses at every
tilt, so the statics can reuse each head pose's IK and moment arms across its tilts.

Beyond the pose, a grid may list *load axes* (`LOAD_AXES`): conditions every head pose is solved at, given as a
list of values, each axis with a default. `gravity_g` is the effective-gravity magnitude |g − a| in g, the base's
acceleration a seen by the neck as a change of gravity (issue 15; the tilt gives the direction). A *condition* is
one tilt at one combination of load values: condition_index = load_index * n_tilts + tilt_index (the first load
axis slowest), sample number = head_index * n_conditions + condition_index. An axis left at its default (one value,
the default) is not part of the grid's record and adds no field to the samples, so every grid without load axes
(and its datasets, shard layout and job id) is byte-identical to one from before load axes existed. To add a load
axis: a `LoadAxis` in `LOAD_AXES` and a field of that name on `GridSpec` (default: the axis's default, alone).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from neckhead.errors import NeckheadError

MAX_HEAD_DEG = 90.0
MAX_SHOULDER_DEG = 45.0
MAX_POSES = 100_000_000


class GridError(NeckheadError, ValueError):
    """An invalid or unknown grid specification."""


@dataclass(frozen=True)
class LoadAxis:
    """A grid axis beyond the pose: a load condition each head pose is solved at, listed as values."""

    name: str
    """The `GridSpec` field, the grid record's key, the inline spec's key and the samples' record field."""
    default: float
    lo: float
    hi: float
    unit: str
    doc: str


LOAD_AXES: Final = (
    LoadAxis(
        "gravity_g",
        1.0,
        0.2,
        2.0,
        "g",
        "effective-gravity magnitude |g - a| in g: the load of a pose held on an accelerating base (issue 15)",
    ),
    LoadAxis(
        "tone",
        0.0,
        0.0,
        1.0,
        "",
        "muscle tone: the static optimum's co-contraction, 0 relaxed to 1 tense (neckhead.biomech.tone; issue 16)",
    ),
)
"""Every load axis, in condition order (the first one slowest)."""


@dataclass(frozen=True)
class Axis:
    start_deg: float
    stop_deg: float
    step_deg: float

    def __post_init__(self) -> None:
        for label, v in (("start", self.start_deg), ("stop", self.stop_deg), ("step", self.step_deg)):
            if not math.isfinite(v):
                raise GridError(f"axis {label} must be finite, got {v}")
        if self.step_deg <= 0:
            raise GridError(f"axis step must be positive, got {self.step_deg}")
        if self.stop_deg < self.start_deg:
            raise GridError(f"axis stop {self.stop_deg} is below its start {self.start_deg}")
        n = (self.stop_deg - self.start_deg) / self.step_deg
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise GridError(
                f"axis {self.start_deg}:{self.stop_deg}:{self.step_deg}: (stop - start) is not a whole number of steps"
            )

    @property
    def count(self) -> int:
        return round((self.stop_deg - self.start_deg) / self.step_deg) + 1

    def values_deg(self) -> np.ndarray:
        values: np.ndarray = self.start_deg + self.step_deg * np.arange(self.count, dtype=np.float64)
        return values

    def spec(self) -> str:
        return f"{self.start_deg:g}:{self.stop_deg:g}:{self.step_deg:g}"


@dataclass(frozen=True)
class ShardPlan:
    """One task's work: head poses [head_start, head_stop) at every tilt."""

    shard_id: int
    head_start: int
    head_stop: int
    n_tilts: int

    @property
    def poses(self) -> int:
        return (self.head_stop - self.head_start) * self.n_tilts

    @property
    def name(self) -> str:
        return f"shard-{self.shard_id:06d}"


@dataclass(frozen=True)
class GridSpec:
    name: str
    yaw: Axis
    pitch: Axis
    shoulder_pitch: Axis
    shoulder_roll: Axis
    shard_head_poses: int
    gravity_g: tuple[float, ...] = (1.0,)
    """Effective-gravity magnitudes (in g) of the `gravity_g` load axis; (1.0,): plain gravity, not an axis."""
    tone: tuple[float, ...] = (0.0,)
    """Muscle tones of the `tone` load axis, in [0, 1]; (0.0,): today's minimum-effort statics, not an axis."""

    def __post_init__(self) -> None:
        for load in LOAD_AXES:
            object.__setattr__(self, load.name, _load_values(load, getattr(self, load.name)))
        for label, axis, bound in (
            ("yaw", self.yaw, MAX_HEAD_DEG),
            ("pitch", self.pitch, MAX_HEAD_DEG),
            ("shoulder_pitch", self.shoulder_pitch, MAX_SHOULDER_DEG),
            ("shoulder_roll", self.shoulder_roll, MAX_SHOULDER_DEG),
        ):
            if max(abs(axis.start_deg), abs(axis.stop_deg)) > bound:
                raise GridError(f"{label} axis {axis.spec()} leaves ±{bound:g}°")
        if self.shard_head_poses < 1:
            raise GridError(f"shard must hold at least one head pose, got {self.shard_head_poses}")
        if self.n_poses > MAX_POSES:
            raise GridError(f"grid has {self.n_poses:,} poses, more than the {MAX_POSES:,} limit")

    @property
    def n_head(self) -> int:
        return self.yaw.count * self.pitch.count

    @property
    def n_tilts(self) -> int:
        return self.shoulder_pitch.count * self.shoulder_roll.count

    @property
    def n_loads(self) -> int:
        """Combinations of load-axis values (1 when every load axis is at its default)."""
        return math.prod(len(getattr(self, axis.name)) for axis in LOAD_AXES)

    @property
    def n_conditions(self) -> int:
        """Samples per head pose: every tilt at every load combination."""
        return self.n_tilts * self.n_loads

    @property
    def n_poses(self) -> int:
        return self.n_head * self.n_conditions

    def load_axes(self) -> tuple[LoadAxis, ...]:
        """The load axes that are part of this grid (those not left at their default)."""
        return tuple(axis for axis in LOAD_AXES if getattr(self, axis.name) != (axis.default,))

    def loads(self) -> np.ndarray:
        """(n_loads, len(LOAD_AXES)) every combination of load values, in condition order (first axis slowest)."""
        combos = itertools.product(*(getattr(self, axis.name) for axis in LOAD_AXES))
        return np.array(list(combos), dtype=np.float64).reshape(self.n_loads, len(LOAD_AXES))

    def conditions(self) -> tuple[np.ndarray, np.ndarray]:
        """Per condition (n_conditions,): its tilt index, and its load values (n_conditions, len(LOAD_AXES))."""
        tilt = np.tile(np.arange(self.n_tilts), self.n_loads)
        return tilt, np.repeat(self.loads(), self.n_tilts, axis=0)

    def head_angles_rad(self, head_index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """(yaw, pitch) radians of head poses, relative to the base."""
        h = np.asarray(head_index)
        yaw = np.radians(self.yaw.values_deg()[h % self.yaw.count])
        pitch = np.radians(self.pitch.values_deg()[h // self.yaw.count])
        return yaw, pitch

    def tilts_rad(self) -> np.ndarray:
        """(n_tilts, 2) radians: (shoulder pitch, shoulder roll), pitch-major."""
        sp = np.radians(self.shoulder_pitch.values_deg())
        sr = np.radians(self.shoulder_roll.values_deg())
        return np.column_stack([np.repeat(sp, len(sr)), np.tile(sr, len(sp))])

    def shards(self) -> list[ShardPlan]:
        k = self.shard_head_poses
        return [
            ShardPlan(i, start, min(start + k, self.n_head), self.n_conditions)
            for i, start in enumerate(range(0, self.n_head, k))
        ]

    def shard(self, shard_id: int) -> ShardPlan:
        plans = self.shards()
        if not 0 <= shard_id < len(plans):
            raise GridError(f"grid {self.name!r} has shards 0..{len(plans) - 1}, not {shard_id}")
        return plans[shard_id]

    def to_dict(self) -> dict[str, Any]:
        """The grid record; a load axis at its default is left out, so older grids keep their record (and job id)."""
        out = asdict(self)
        for axis in LOAD_AXES:
            if getattr(self, axis.name) == (axis.default,):
                del out[axis.name]
            else:
                out[axis.name] = list(getattr(self, axis.name))
        out["n_poses"] = self.n_poses
        out["n_head_poses"] = self.n_head
        out["n_tilts"] = self.n_tilts
        out["n_shards"] = len(self.shards())
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GridSpec:
        try:
            axes = {k: Axis(**d[k]) for k in ("yaw", "pitch", "shoulder_pitch", "shoulder_roll")}
            shard = d["shard_head_poses"]
            if not isinstance(shard, int) or isinstance(shard, bool):
                raise GridError(f"shard_head_poses must be an integer, got {shard!r}")
            loads = {axis.name: tuple(d[axis.name]) for axis in LOAD_AXES if axis.name in d}
            return cls(name=str(d["name"]), shard_head_poses=shard, **axes, **loads)  # type: ignore[arg-type]
        except GridError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise GridError(f"invalid grid record: {exc}") from exc


def _load_values(axis: LoadAxis, values: Any) -> tuple[float, ...]:
    """A load axis's values as floats: non-empty, finite, strictly increasing, within the axis's bounds."""
    if isinstance(values, str | bytes) or not hasattr(values, "__iter__"):
        raise GridError(f"{axis.name} must be a list of numbers, got {values!r}")
    out: list[float] = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise GridError(f"{axis.name} values must be finite numbers, got {v!r}")
        out.append(float(v))
    if not out:
        raise GridError(f"{axis.name} needs at least one value")
    if any(b <= a for a, b in itertools.pairwise(out)):
        raise GridError(f"{axis.name} values must increase, got {out}")
    if out[0] < axis.lo or out[-1] > axis.hi:
        raise GridError(f"{axis.name} values must lie in [{axis.lo:g}, {axis.hi:g}] {axis.unit}, got {out}")
    return tuple(out)


def _grid(name: str, head: tuple[float, float, float], shoulders: tuple[float, float, float], shard: int) -> GridSpec:
    return GridSpec(name, Axis(*head), Axis(*head), Axis(*shoulders), Axis(*shoulders), shard)


GRIDS: dict[str, GridSpec] = {
    # docs/architecture.md §3: θ, φ ∈ [-50°, 50°] step 1°, shoulders ±25° step 5°: 101²·11² = 1,234,321 poses, 301
    # shards.
    "paper": _grid("paper", (-50.0, 50.0, 1.0), (-25.0, 25.0, 5.0), 34),
    # 41²·11² = 203,401 poses in 50 shards: the paper's shoulder grid at 2.5° head steps (the demo's dataset).
    "small": _grid("small", (-50.0, 50.0, 2.5), (-25.0, 25.0, 5.0), 34),
    # 11²·3² = 1,089 poses in 11 shards: tests.
    "tiny": _grid("tiny", (-50.0, 50.0, 10.0), (-25.0, 25.0, 25.0), 11),
    # issue 15 §3: shoulders ±35° in pitch and roll (step 5°), head ±50° at 2° steps: 51²·15² = 585,225 poses in 153
    # shards (17 head poses x 225 tilts each). 2° rather than the paper's 1°: the dataset stays under 1 GB and its
    # datagen within one heavy-job slot here; the closed-loop aggregation labels the states between grid points.
    "wide": _grid("wide", (-50.0, 50.0, 2.0), (-35.0, 35.0, 5.0), 17),
}

_POSE_KEYS = {"yaw", "pitch", "shoulder_pitch", "shoulder_roll", "shoulders", "head", "shard"}
_KEYS = _POSE_KEYS | {a.name for a in LOAD_AXES}
_KEYS_HELP = ", ".join([*sorted(_POSE_KEYS), *(a.name for a in LOAD_AXES)])


def parse_grid(text: str) -> GridSpec:
    """A named grid, a JSON file holding a grid record, or inline `head=-30:30:5,shoulders=-20:20:10,shard=20`.

    Inline keys: yaw, pitch (or head for both), shoulder_pitch, shoulder_roll (or shoulders for both), each
    start:stop:step in degrees, shard (head poses per shard), and each load axis (`LOAD_AXES`, e.g.
    gravity_g=0.6:1.4:0.2, in its own unit). Unset axes default to the `paper` grid (load axes: their default).
    """
    if text in GRIDS:
        return GRIDS[text]
    if text.endswith(".json"):
        return _grid_file(Path(text))
    if "=" not in text:
        raise GridError(
            f"unknown grid {text!r}; choose {', '.join(GRIDS)}, a .json grid file or an inline spec "
            "like head=-30:30:5,shoulders=-20:20:10,shard=20"
        )
    return _inline_grid(text)


def _grid_file(path: Path) -> GridSpec:
    if not path.is_file():
        raise GridError(f"grid file not found: {path}")
    try:
        return GridSpec.from_dict(json.loads(path.read_text()))
    except json.JSONDecodeError as exc:
        raise GridError(f"grid file {path} is not JSON: {exc}") from exc


def _inline_grid(text: str) -> GridSpec:
    """`key=value,...` over the `paper` grid's axes and shard size (see parse_grid)."""
    base = GRIDS["paper"]
    axes: dict[str, Axis] = {
        "yaw": base.yaw,
        "pitch": base.pitch,
        "shoulder_pitch": base.shoulder_pitch,
        "shoulder_roll": base.shoulder_roll,
    }
    shard = base.shard_head_poses
    loads: dict[str, tuple[float, ...]] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in _KEYS:
            raise GridError(f"bad grid item {item!r}; keys: {_KEYS_HELP}")
        if key == "shard":
            try:
                shard = int(value)
            except ValueError as exc:
                raise GridError(f"shard must be an integer, got {value!r}") from exc
            continue
        load = next((a for a in LOAD_AXES if a.name == key), None)
        if load is not None:
            loads[key] = tuple(round(float(v), 9) for v in _inline_axis(key, value).values_deg())
            continue
        axis = _inline_axis(key, value)
        for name in {"head": ("yaw", "pitch"), "shoulders": ("shoulder_pitch", "shoulder_roll")}.get(key, (key,)):
            axes[name] = axis
    return GridSpec(name="custom", shard_head_poses=shard, **axes, **loads)  # type: ignore[arg-type]


def _inline_axis(key: str, value: str) -> Axis:
    parts = value.split(":")
    if len(parts) != 3:
        raise GridError(f"{key} must be start:stop:step in degrees, got {value!r}")
    try:
        return Axis(*(float(p) for p in parts))
    except ValueError as exc:
        raise GridError(f"{key}: {exc}") from exc
