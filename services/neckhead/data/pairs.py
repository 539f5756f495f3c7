"""Training pairs (Nakada & Terzopoulos 2015, docs/architecture.md §3): (current pose i, target pose j) at one
shoulder tilt.

A pair joins two feasible poses with the same condition: the same tilt (same `tilt_index`, so the same shoulder
base) and the same load values (`neckhead.data.grid.LOAD_AXES`, e.g. the effective-gravity magnitude `gravity_g`;
a dataset without a load axis has every sample at the axis's default). The network's output is the 72 activations
that hold pose j; its input is one of three variants (`PairInputs`):

* ``"activations"`` (archs sda, mlp): [θe, φe, a_i], the egocentric angular error of target j seen from the
  head frame of pose i, v = R_rel(i)^T · R_rel(j) · e_x, θe = atan2(v_y, v_x), φe = atan2(v_z, hypot(v_x, v_y)),
  then the current activations a_i.
* ``"state"`` (arch state): [θe, φe, yaw_i, pitch_i, g_base], with g_base = gravity_g · R_tilt^T · (0, 0, -1) the
  effective gravity in the base frame, in g (a unit vector at 1 g): what the closed loop's base accelerometer senses
  (the specific force, negated), so the network knows the load as well as its direction.
* ``"target"`` (arch shallow, Lee & Terzopoulos 2006): R_rel(j) · e_x, the target's forward vector relative to the
  base; it carries no shoulder-tilt information, deliberately.

A dataset whose grid has the `tone` load axis (muscle tone, `neckhead.biomech.tone`) adds one last input column,
``tone`` (`TONE_COLUMN`), to every variant: both poses of a pair share it (it is part of the condition), so the
network learns the co-contracted optimum of the tone it is asked for (the SdA: 75 inputs instead of 74). A dataset
without the axis keeps today's columns, so older models stay valid.

Conventions (as `neckhead.biomech.frames.head_quat` and `neckhead.biomech.frames.base_rotations`, which this module
may not import): R_rel(yaw, pitch) = Rz(yaw) · Ry(-pitch), forward axis +x, yaw positive to the left, pitch
positive up; R_tilt = R_y(shoulder_pitch) · R_x(shoulder_roll). Angles in radians.

Sampling draws i uniformly over all poses, j uniformly among the poses of i's tilt, and keeps the pairs whose head
directions lie within `PairSpec.max_error_deg` of each other (i == j included), redrawing the rest; it is
vectorized, and its output depends only on the table, the spec and the generator's state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from neckhead.data.grid import LOAD_AXES
from neckhead.data.reader import Dataset

PairInputs = Literal["activations", "state", "target"]
INPUT_VARIANTS: tuple[str, ...] = get_args(PairInputs)

N_MUSCLES = 72
"""Activations per pose in the built-in model (the width of a_i and of the targets)."""

FIELDS = ("yaw_rad", "pitch_rad", "shoulder_pitch_rad", "shoulder_roll_rad", "tilt_index", "head_index", "activations")
"""The dataset fields a `PoseTable` needs; the load-axis fields (`LOAD_AXES`) are read too when a dataset has them."""

INPUT_NAMES: dict[str, list[str]] = {
    "activations": ["ego_yaw_error_rad", "ego_pitch_error_rad"],
    "state": [
        "ego_yaw_error_rad",
        "ego_pitch_error_rad",
        "yaw_i_rad",
        "pitch_i_rad",
        "gravity_base_x",
        "gravity_base_y",
        "gravity_base_z",
    ],
    "target": ["target_forward_x", "target_forward_y", "target_forward_z"],
}
"""The named input columns of each variant; "activations" continues with one ``act_i:<muscle>`` per muscle."""

TONE_COLUMN = "tone"
"""The last input column of a network trained on a tone axis (absent otherwise)."""

_MAX_BATCH = 1 << 20
_PROBE = 1 << 14
_ANGLE_SLACK = 1e-12


def _check_inputs(inputs: str) -> None:
    if inputs not in INPUT_VARIANTS:
        raise ValueError(f"unknown pair inputs {inputs!r}; choose one of {', '.join(INPUT_VARIANTS)}")


def input_columns(inputs: PairInputs, muscle_names: Sequence[str], tone: bool = False) -> list[str]:
    """A name for every input column of a variant (the activation columns need the model's muscle names); `tone`:
    the tone column last (a dataset with the tone axis)."""
    _check_inputs(inputs)
    names = list(INPUT_NAMES[inputs])
    if inputs == "activations":
        names += [f"act_i:{name}" for name in muscle_names]
    return names + ([TONE_COLUMN] if tone else [])


def n_inputs(inputs: PairInputs, n_muscles: int = N_MUSCLES, tone: bool = False) -> int:
    """Input width of a variant: 2 + n_muscles (activations), 7 (state) or 3 (target); one more with `tone`."""
    _check_inputs(inputs)
    return len(INPUT_NAMES[inputs]) + (n_muscles if inputs == "activations" else 0) + int(tone)


def forward_vectors(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(n, 3) unit head-forward vectors relative to the base: R_rel(yaw, pitch) · e_x."""
    yaw, pitch = np.asarray(yaw_rad, dtype=np.float64), np.asarray(pitch_rad, dtype=np.float64)
    cp = np.cos(pitch)
    out: np.ndarray = np.stack([cp * np.cos(yaw), cp * np.sin(yaw), np.sin(pitch)], axis=-1)
    return out


def egocentric_error(
    yaw_i: np.ndarray, pitch_i: np.ndarray, yaw_j: np.ndarray, pitch_j: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(θe, φe) radians: direction of head pose j in the head frame of pose i (both relative to one base)."""
    yi, pi = np.asarray(yaw_i, dtype=np.float64), np.asarray(pitch_i, dtype=np.float64)
    d = forward_vectors(yaw_j, pitch_j)
    # R_rel(i)^T = Ry(pitch_i) · Rz(-yaw_i)
    cy, sy, cp, sp = np.cos(yi), np.sin(yi), np.cos(pi), np.sin(pi)
    ux = cy * d[..., 0] + sy * d[..., 1]
    uy = -sy * d[..., 0] + cy * d[..., 1]
    uz = d[..., 2]
    vx = cp * ux + sp * uz
    vz = -sp * ux + cp * uz
    theta: np.ndarray = np.arctan2(uy, vx)
    phi: np.ndarray = np.arctan2(vz, np.hypot(vx, uy))
    return theta, phi


def gravity_in_base(shoulder_pitch_rad: np.ndarray, shoulder_roll_rad: np.ndarray) -> np.ndarray:
    """(n, 3) unit gravity direction in the base frame: R_tilt^T · (0, 0, -1), R_tilt = R_y(pitch) · R_x(roll)."""
    sp, sr = np.asarray(shoulder_pitch_rad, dtype=np.float64), np.asarray(shoulder_roll_rad, dtype=np.float64)
    out: np.ndarray = np.stack([np.sin(sp), -np.cos(sp) * np.sin(sr), -np.cos(sp) * np.cos(sr)], axis=-1)
    return out


@dataclass(frozen=True)
class PairSpec:
    """Which inputs a pair carries, and the largest angle (degrees) between the two head directions."""

    inputs: PairInputs = "activations"
    max_error_deg: float = 40.0

    def __post_init__(self) -> None:
        _check_inputs(self.inputs)
        bound = self.max_error_deg
        if isinstance(bound, bool) or not isinstance(bound, int | float) or not 0.0 < bound <= 180.0:
            raise ValueError(f"max_error_deg must be a number in (0, 180] degrees, got {bound!r}")

    @property
    def n_inputs(self) -> int:
        return n_inputs(self.inputs)


class PoseTable:
    """The feasible poses of one split, grouped by shoulder tilt (rows sorted once by `tilt_index`)."""

    def __init__(self, arrays: dict[str, np.ndarray], muscle_names: Sequence[str] | None = None) -> None:
        missing = [name for name in FIELDS if name not in arrays]
        if missing:
            raise ValueError(f"pose table needs fields {', '.join(missing)}")
        n = len(arrays["yaw_rad"])
        if n == 0:
            raise ValueError("pose table is empty: no feasible poses in this split")
        for name in FIELDS:
            arr = np.asarray(arrays[name])
            want_ndim = 2 if name == "activations" else 1
            if arr.ndim != want_ndim or arr.shape[0] != n:
                raise ValueError(
                    f"field {name!r} has shape {arr.shape}; want {n} rows{' of activations' if want_ndim == 2 else ''}"
                )
        self.yaw_rad = np.ascontiguousarray(arrays["yaw_rad"], dtype=np.float64)
        self.pitch_rad = np.ascontiguousarray(arrays["pitch_rad"], dtype=np.float64)
        self.shoulder_pitch_rad = np.ascontiguousarray(arrays["shoulder_pitch_rad"], dtype=np.float64)
        self.shoulder_roll_rad = np.ascontiguousarray(arrays["shoulder_roll_rad"], dtype=np.float64)
        self.tilt_index = np.ascontiguousarray(arrays["tilt_index"], dtype=np.int64)
        self.head_index = np.ascontiguousarray(arrays["head_index"], dtype=np.int64)
        self.activations = np.ascontiguousarray(arrays["activations"], dtype=np.float32)
        """(n, n_muscles) float32: the network's targets, so stored at the width it trains on."""
        self.loads = {
            axis.name: np.ascontiguousarray(arrays[axis.name], dtype=np.float64)
            if axis.name in arrays
            else np.full(n, axis.default)
            for axis in LOAD_AXES
        }
        """Each load axis's value per row (the axis's default for a dataset without it)."""
        self.gravity_g = self.loads["gravity_g"]
        self.has_tone = "tone" in arrays
        """The dataset has the tone axis: its pairs carry the tone as their last input column."""
        if self.activations.shape[1] == 0:
            raise ValueError("pose table has no activation columns")
        for name in ("yaw_rad", "pitch_rad", "shoulder_pitch_rad", "shoulder_roll_rad", "activations"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"field {name!r} holds non-finite values (only feasible poses belong in a table)")
        if muscle_names is not None and len(muscle_names) != self.n_muscles:
            raise ValueError(f"{len(muscle_names)} muscle names for {self.n_muscles} activation columns")
        self.muscle_names: list[str] | None = None if muscle_names is None else list(muscle_names)

        self.condition = _condition_keys(self.tilt_index, self.loads)
        """Each row's condition (tilt and load values) as one integer: pairs are drawn within one condition."""
        self.order: np.ndarray = np.argsort(self.condition, kind="stable")
        """Row numbers sorted by condition; group g holds order[group_start[g]:group_start[g] + group_size[g]]."""
        sorted_keys = self.condition[self.order]
        self.tilts, self.group_start, self.group_size = np.unique(sorted_keys, return_index=True, return_counts=True)
        self.group_of: np.ndarray = np.searchsorted(self.tilts, self.condition)
        """Each row's group number (position of its condition in `tilts`)."""
        first = self.order[self.group_start[self.group_of]]
        if not (
            np.array_equal(self.shoulder_pitch_rad, self.shoulder_pitch_rad[first])
            and np.array_equal(self.shoulder_roll_rad, self.shoulder_roll_rad[first])
        ):
            raise ValueError("rows with one tilt_index have different shoulder angles")
        self.forward: np.ndarray = forward_vectors(self.yaw_rad, self.pitch_rad)
        """(n, 3) head-forward vectors relative to the base."""

    @classmethod
    def from_dataset(cls, dataset: Dataset, split: str | None) -> PoseTable:
        """The feasible poses of a split ("train", "val", "test", or None for all); infeasible ones are left out."""
        present = {name for name, *_ in dataset.manifest["record"]["fields"]}
        fields = FIELDS + tuple(axis.name for axis in LOAD_AXES if axis.name in present)
        arrays = dataset.load(fields, split=split, statuses=("feasible",))
        if not arrays:
            raise ValueError(f"dataset has no shards to read poses from (split {split!r})")
        return cls(arrays, muscle_names=dataset.muscle_names)

    def __len__(self) -> int:
        return len(self.yaw_rad)

    @property
    def n_muscles(self) -> int:
        return int(self.activations.shape[1])

    @property
    def n_tilts(self) -> int:
        return len(self.tilts)


def _condition_keys(tilt_index: np.ndarray, loads: dict[str, np.ndarray]) -> np.ndarray:
    """One integer per row for (tilt, load values): the tilt index alone when no load axis varies (today's groups)."""
    key = tilt_index.astype(np.int64)
    for values in loads.values():
        levels, rank = np.unique(values, return_inverse=True)
        if len(levels) > 1:
            key = key * len(levels) + rank.astype(np.int64)
    return key


class PairSampler:
    """Draws same-tilt (i, j) pairs within the spec's angular bound and builds their (inputs, targets)."""

    def __init__(self, table: PoseTable, spec: PairSpec) -> None:
        self.table = table
        self.spec = spec
        self._cos_bound = -1.0 if spec.max_error_deg >= 180.0 else math.cos(math.radians(spec.max_error_deg))
        # The share of draws within the bound, from a fixed-seed probe: it only sizes the batches of a call.
        i, j = self._draw(_PROBE, np.random.default_rng(0))
        self._acceptance = max(float(np.mean(self._within(i, j))), 1.0 / _PROBE)

    @property
    def n_inputs(self) -> int:
        return n_inputs(self.spec.inputs, self.table.n_muscles, self.table.has_tone)

    def input_columns(self) -> list[str]:
        names = self.table.muscle_names
        if names is None:
            names = [str(k) for k in range(self.table.n_muscles)]
        return input_columns(self.spec.inputs, names, self.table.has_tone)

    def _draw(self, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """m same-tilt pairs: i uniform over all rows, j uniform over i's tilt group."""
        t = self.table
        i = rng.integers(0, len(t), size=m)
        g = t.group_of[i]
        j = t.order[t.group_start[g] + rng.integers(0, t.group_size[g])]
        return i, j

    def _within(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        forward = self.table.forward
        cos = np.einsum("ij,ij->i", np.take(forward, i, axis=0), np.take(forward, j, axis=0))
        within: np.ndarray = cos >= self._cos_bound - _ANGLE_SLACK
        return within

    def sample_indices(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) int64 row numbers into the table, n of each: same tilt, head directions within the bound."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"number of pairs must be a non-negative integer, got {n!r}")
        got_i: list[np.ndarray] = []
        got_j: list[np.ndarray] = []
        have = 0
        while have < n:  # ends: i == j always lies within the bound
            need = n - have
            m = min(_MAX_BATCH, math.ceil(need / self._acceptance * 1.1) + 16)
            i, j = self._draw(m, rng)
            keep = np.flatnonzero(self._within(i, j))[:need]
            got_i.append(i[keep])
            got_j.append(j[keep])
            have += len(keep)
        if not got_i:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(got_i).astype(np.int64), np.concatenate(got_j).astype(np.int64)

    def make_inputs(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(inputs (n, n_in), targets (n, n_muscles)) float32 for given same-tilt row pairs."""
        t = self.table
        i, j = np.asarray(i), np.asarray(j)
        if i.ndim != 1 or i.shape != j.shape:
            raise ValueError(f"pair indices must be two 1-D arrays of one length, got shapes {i.shape} and {j.shape}")
        if not (np.issubdtype(i.dtype, np.integer) and np.issubdtype(j.dtype, np.integer)) and len(i):
            raise ValueError("pair indices must be integers")
        i, j = i.astype(np.int64), j.astype(np.int64)
        if len(i) and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= len(t)):
            raise ValueError(f"pair indices must lie in [0, {len(t)})")
        if not np.array_equal(t.condition[i], t.condition[j]):
            raise ValueError("a pair's two poses must share their shoulder tilt (tilt_index) and load values")
        y = np.take(t.activations, j, axis=0)
        x = np.empty((len(i), self.n_inputs), dtype=np.float32)
        inputs = self.spec.inputs
        if t.has_tone:
            x[:, -1] = t.loads["tone"][i]
        if inputs == "target":
            x[:, :3] = np.take(t.forward, j, axis=0)
            return x, y
        yaw_i, pitch_i = t.yaw_rad[i], t.pitch_rad[i]
        x[:, 0], x[:, 1] = egocentric_error(yaw_i, pitch_i, t.yaw_rad[j], t.pitch_rad[j])
        if inputs == "activations":
            x[:, 2 : 2 + t.n_muscles] = np.take(t.activations, i, axis=0)
        else:
            x[:, 2], x[:, 3] = yaw_i, pitch_i
            x[:, 4:7] = gravity_in_base(t.shoulder_pitch_rad[i], t.shoulder_roll_rad[i]) * t.gravity_g[i, None]
        return x, y

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n random pairs: inputs (n, n_in) and targets (n, n_muscles), float32."""
        return self.make_inputs(*self.sample_indices(n, rng))

    def fixed_indices(self, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """The (i, j) rows of the deterministic evaluation set `fixed(n, seed)`."""
        return self.sample_indices(n, np.random.default_rng(seed))

    def fixed(self, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """A deterministic evaluation set: the same n pairs for the same (n, seed), whatever was sampled before."""
        return self.make_inputs(*self.fixed_indices(n, seed))
