"""`/v1/activations` request fields, derived from a model card's input columns (no framework, numpy only).

A model's input columns (`neckhead.data.pairs.input_columns`) are runs of known groups; each group is filled from
one user-facing field, in degrees where the network wants radians:

========================  =================================================  ==========================
field                     columns                                            units, bounds
========================  =================================================  ==========================
``gaze_error_deg`` [2]    ego_yaw_error_rad, ego_pitch_error_rad             degrees; yaw ±180, pitch ±90
``activations`` [72]      act_i:<muscle> for every output muscle, in order   0..1
``head_direction_deg`` [2] yaw_i_rad, pitch_i_rad                            degrees; yaw ±180, pitch ±90
``gravity_base`` [3]      gravity_base_x/_y/_z                               g; norm 0.25 .. 2 (1 at rest)
``target_forward`` [3]    target_forward_x/_y/_z                             unit vector (norm 1 ± 0.01)
``tone`` [1], optional     tone (last; networks trained on a tone axis)       0 relaxed .. 1 tense
========================  =================================================  ==========================

So the paper's SdA (and the mlp) take ``gaze_error_deg`` + ``activations``, the proprioceptive ``state`` net takes
``gaze_error_deg`` + ``head_direction_deg`` + ``gravity_base``, the shallow baseline ``target_forward``. A value is
one state ([w]) or a batch ([B, w]); all fields of a request agree. Values are checked (numbers, not booleans or
strings; finite; in bounds) before anything runs, so bad input is an error, never a silently wrong answer.

``tone`` (muscle tone, `neckhead.biomech.tone`) is optional: a model trained on a tone axis (75 inputs for the SdA)
takes it as [τ] per state, [[τ], ...] per batch, or one number for every state, and tone 0 when it is left out; a
model trained without one (74 inputs) refuses it, since it cannot honour it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ACT_PREFIX = "act_i:"
TONE = "tone"
"""The optional field (and input column, `neckhead.data.pairs.TONE_COLUMN`) of muscle tone."""
UNIT_NORM_TOLERANCE = 0.01
SPECIFIC_FORCE_NORM_G = (0.25, 2.0)
"""The effective gravity a wagon's shoulder base can sense (gravity minus its acceleration, in g): the farm solves
0.6-1.4 g (`docs/data-farm.md`); a bump or braking beyond that is still a real state, so only the implausible is
refused."""
_NUMBER_TYPES = frozenset({int, float})


class FieldError(ValueError):
    """A request body that does not fit the model's fields (the message says exactly how)."""


class BatchTooLargeError(ValueError):
    """More rows than the server's batch limit (413)."""


@dataclass(frozen=True)
class FieldSpec:
    name: str
    columns: tuple[str, ...]
    """The model columns this field fills, in order; empty for the activations (one per output muscle)."""
    units: str
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    scale: float = 1.0
    """Multiplier from the field's units to the network's (degrees -> radians)."""
    norm_range: tuple[float, float] | None = None
    """Bounds on the vector's length (a unit vector: 1 ± UNIT_NORM_TOLERANCE); None for no such bound."""
    description: str = ""

    @property
    def norm_text(self) -> str:
        if self.norm_range is None:
            return ""
        lo, hi = self.norm_range
        return "norm 1" if math.isclose(lo + hi, 2.0) and hi - lo < 0.1 else f"norm {lo:g} .. {hi:g}"


DEG = math.pi / 180.0
KNOWN_FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec(
        "gaze_error_deg",
        ("ego_yaw_error_rad", "ego_pitch_error_rad"),
        "degrees",
        (-180.0, -90.0),
        (180.0, 90.0),
        DEG,
        description="egocentric error (yaw, pitch) of the target seen from the head frame",
    ),
    FieldSpec(
        "activations",
        (),
        "activation 0..1",
        (0.0,),
        (1.0,),
        description="the current activation of every muscle, in the model's output (muscle) order",
    ),
    FieldSpec(
        "head_direction_deg",
        ("yaw_i_rad", "pitch_i_rad"),
        "degrees",
        (-180.0, -90.0),
        (180.0, 90.0),
        DEG,
        description="the head's direction (yaw, pitch) relative to the shoulder base",
    ),
    FieldSpec(
        "gravity_base",
        ("gravity_base_x", "gravity_base_y", "gravity_base_z"),
        "g",
        (-2.0, -2.0, -2.0),
        (2.0, 2.0, 2.0),
        norm_range=SPECIFIC_FORCE_NORM_G,
        description="the effective gravity the base's accelerometer senses (gravity minus the wagon's acceleration) "
        "in the shoulder-base frame, in g: the direction of gravity, length 1, when the base is still",
    ),
    FieldSpec(
        "target_forward",
        ("target_forward_x", "target_forward_y", "target_forward_z"),
        "unit vector",
        (-1.0, -1.0, -1.0),
        (1.0, 1.0, 1.0),
        norm_range=(1.0 - UNIT_NORM_TOLERANCE, 1.0 + UNIT_NORM_TOLERANCE),
        description="the target head's forward vector relative to the shoulder base",
    ),
    FieldSpec(
        TONE,
        (TONE,),
        "tone 0..1",
        (0.0,),
        (1.0,),
        description="muscle tone, 0 relaxed to 1 tense (optional; 0 when left out; only models with a tone input)",
    ),
)
_BY_NAME = {spec.name: spec for spec in KNOWN_FIELDS}
CONTROL_KEYS = frozenset({"model", "version"})


@dataclass(frozen=True)
class BoundField:
    spec: FieldSpec
    start: int
    stop: int

    @property
    def width(self) -> int:
        return self.stop - self.start

    def describe(self) -> str:
        return f"{self.spec.name} [{self.width}] ({self.spec.units})"


@dataclass(frozen=True)
class InputPlan:
    """How a model's input row is assembled from request fields (with row-wide bounds and unit scales, so a request
    is checked and converted in a handful of vectorized operations)."""

    fields: tuple[BoundField, ...]
    n_in: int
    lo: np.ndarray = field(init=False, repr=False, compare=False)
    hi: np.ndarray = field(init=False, repr=False, compare=False)
    scale: np.ndarray = field(init=False, repr=False, compare=False)
    normed: tuple[BoundField, ...] = field(init=False, repr=False, compare=False)
    names: tuple[str, ...] = field(init=False, repr=False, compare=False)
    name_set: frozenset[str] = field(init=False, repr=False, compare=False)
    """The field names, in column order and as a set (each request is checked against them)."""

    def __post_init__(self) -> None:
        lo, hi, scale = np.empty(self.n_in), np.empty(self.n_in), np.empty(self.n_in)
        for f in self.fields:
            lo[f.start : f.stop], hi[f.start : f.stop], scale[f.start : f.stop] = f.spec.lo, f.spec.hi, f.spec.scale
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "normed", tuple(f for f in self.fields if f.spec.norm_range is not None))
        object.__setattr__(self, "names", tuple(f.spec.name for f in self.fields))
        object.__setattr__(self, "name_set", frozenset(self.names))

    def describe(self) -> str:
        return ", ".join(f.describe() for f in self.fields)

    def to_dict(self) -> list[dict[str, Any]]:
        return [
            {
                "name": f.spec.name,
                "width": f.width,
                "units": f.spec.units,
                "columns": [f.start, f.stop],
                "description": f.spec.description,
            }
            for f in self.fields
        ]


def plan_inputs(input_columns: Sequence[str], output_columns: Sequence[str]) -> InputPlan:
    """The field plan of a model, or FieldError saying which columns have no /v1 field."""
    columns, bound, i = list(input_columns), [], 0
    used: set[str] = set()
    while i < len(columns):
        column = columns[i]
        if column.startswith(ACT_PREFIX):
            expected = [f"{ACT_PREFIX}{m}" for m in output_columns]
            if columns[i : i + len(expected)] != expected:
                raise FieldError(
                    f"input columns {i}.. are activations but not one per output muscle in output order; "
                    "use /v2 with raw input tensors"
                )
            spec, width = _BY_NAME["activations"], len(expected)
        else:
            match = [s for s in KNOWN_FIELDS if s.columns and tuple(columns[i : i + len(s.columns)]) == s.columns]
            if not match:
                raise FieldError(f"input column {i} {column!r} has no /v1 field; use /v2 with raw input tensors")
            spec, width = match[0], len(match[0].columns)
        if spec.name in used:
            raise FieldError(f"field {spec.name} would fill two column groups; use /v2 with raw input tensors")
        used.add(spec.name)
        bound.append(BoundField(spec, i, i + width))
        i += width
    return InputPlan(tuple(bound), len(columns))


def _numbers(value: Any, name: str, width: int, max_batch: int) -> np.ndarray:
    """A [width] or [B, width] JSON array of numbers as float64, or FieldError naming what is wrong."""
    if not isinstance(value, list):
        raise FieldError(
            f"{name} must be an array of {width} numbers or an array of such arrays, not {_json_type(value)}"
        )
    if not value:
        raise FieldError(
            f"{name} is empty: send [{width}] numbers for one state or [[{width}], ...] for a batch of at least one"
        )
    if isinstance(value[0], list):
        if len(value) > max_batch:
            raise BatchTooLargeError(f"a batch of {len(value)} exceeds the limit of {max_batch} states per request")
        for r, row in enumerate(value):
            if not isinstance(row, list) or len(row) != width:
                got = f"{len(row)} values" if isinstance(row, list) else _json_type(row)
                raise FieldError(f"{name}[{r}] must be {width} numbers, got {got}")
            if not set(map(type, row)) <= _NUMBER_TYPES:
                bad = next(v for v in row if type(v) not in _NUMBER_TYPES)
                raise FieldError(f"{name}[{r}] must hold numbers only, found {_json_type(bad)}")
    else:
        if len(value) != width:
            raise FieldError(f"{name} must be {width} numbers (or a batch [[{width}], ...]), got {len(value)} values")
        if not set(map(type, value)) <= _NUMBER_TYPES:
            bad = next(v for v in value if type(v) not in _NUMBER_TYPES)
            raise FieldError(f"{name} must hold numbers only, found {_json_type(bad)}")
    try:
        return np.asarray(value, dtype=np.float64)
    except (OverflowError, ValueError) as exc:
        raise FieldError(f"{name}: {exc}") from exc


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "an array"
    return type(value).__name__


def _diagnose(x: np.ndarray, plan: InputPlan, batched: bool) -> FieldError:
    """The first bad value of an assembled (B, n_in) row block (user units), named by field and index."""
    r, c = (int(k) for k in np.argwhere(~((x >= plan.lo) & (x <= plan.hi)))[0])
    bound = next(f for f in plan.fields if f.start <= c < f.stop)
    spec, j = bound.spec, c - bound.start
    where = f"{spec.name}[{r}][{j}]" if batched else f"{spec.name}[{j}]"
    value = float(x[r, c])
    if not math.isfinite(value):
        return FieldError(f"{where} is not a finite number")
    lo, hi = plan.lo[c], plan.hi[c]
    return FieldError(f"{where} = {value:g} is out of range: {spec.units}, [{lo:g}, {hi:g}]")


def _check_norm(x: np.ndarray, bound: BoundField, batched: bool) -> None:
    assert bound.spec.norm_range is not None
    lo, hi = bound.spec.norm_range
    norms = np.linalg.norm(x[:, bound.start : bound.stop], axis=1)
    off = (norms < lo) | (norms > hi)
    if off.any():
        r = int(np.argmax(off))
        where = f"{bound.spec.name}[{r}]" if batched else bound.spec.name
        if hi - lo <= 2 * UNIT_NORM_TOLERANCE + 1e-12:
            need = f"must be a unit vector (norm 1 ± {UNIT_NORM_TOLERANCE:g})"
        else:
            need = f"must have a norm within [{lo:g}, {hi:g}] {bound.spec.units}"
        raise FieldError(f"{where} {need}, its norm is {float(norms[r]):.4g}")


def assemble(plan: InputPlan, body: dict[str, Any], model_label: str, max_batch: int) -> tuple[np.ndarray, bool]:
    """The (B, n_in) float32 network input from a /v1 request body, and whether the request was a batch.

    Raises FieldError (unknown or missing fields, wrong shapes, non-numbers, out-of-range or non-finite values,
    rows disagreeing) or BatchTooLargeError.
    """
    body = _with_tone(plan, body, model_label)
    given = body.keys() - CONTROL_KEYS
    if given != plan.name_set:
        unknown, missing = sorted(given - plan.name_set), [n for n in plan.names if n not in given]
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown field{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}")
        raise FieldError(f"model {model_label} takes {plan.describe()}: {'; '.join(parts)}")
    x = _one_state(plan, body)
    if x is not None:  # the control tick: one state, every field a flat list of numbers of the right length
        batched = False
    else:
        x, batched = _rows(plan, body, max_batch)
    if not ((x >= plan.lo) & (x <= plan.hi)).all():  # also false for NaN
        raise _diagnose(x, plan, batched)
    for bound in plan.normed:
        _check_norm(x, bound, batched)
    x *= plan.scale
    return x.astype(np.float32), batched


def _with_tone(plan: InputPlan, body: dict[str, Any], model_label: str) -> dict[str, Any]:
    """The optional tone made explicit: 0 when left out, one number spread over every state of a batch; refused
    by a model without a tone input."""
    if TONE not in plan.name_set:
        if TONE in body:
            raise FieldError(
                f"model {model_label} has no tone input (it was trained without a tone axis): leave tone out, "
                "or serve a model trained on a tone grid"
            )
        return body
    value = body.get(TONE, 0.0)
    if type(value) not in _NUMBER_TYPES:
        return body
    others = [body.get(f.spec.name) for f in plan.fields if f.spec.name != TONE]
    ref = next((v for v in others if v is not None), None)
    if isinstance(ref, list) and ref and isinstance(ref[0], list):  # a batch: the same tone for every state
        return {**body, TONE: [[value]] * len(ref)}
    return {**body, TONE: [value]}


def _one_state(plan: InputPlan, body: dict[str, Any]) -> np.ndarray | None:
    """(1, n_in) float64 when every field is a flat list of numbers of its width; None to take the general path
    (batches, and every malformed request, whose error that path words)."""
    flat: list[Any] = []
    for bound in plan.fields:
        value = body[bound.spec.name]
        if type(value) is not list or len(value) != bound.width:
            return None
        flat += value
    if not set(map(type, flat)) <= _NUMBER_TYPES:
        return None
    try:
        return np.asarray(flat, dtype=np.float64).reshape(1, plan.n_in)
    except (OverflowError, ValueError):
        return None


def _rows(plan: InputPlan, body: dict[str, Any], max_batch: int) -> tuple[np.ndarray, bool]:
    arrays: list[tuple[BoundField, np.ndarray]] = []
    batch, batched = 1, False
    for i, bound in enumerate(plan.fields):
        name = bound.spec.name
        arr = _numbers(body[name], name, bound.width, max_batch)
        is_batch, rows = arr.ndim == 2, arr.shape[0] if arr.ndim == 2 else 1
        if i == 0:
            batched, batch = is_batch, rows
        elif is_batch != batched:
            raise FieldError(
                f"{name} is {'a batch' if is_batch else 'one state'} but {arrays[0][0].spec.name} is "
                f"{'a batch' if batched else 'one state'}: send every field the same way"
            )
        elif rows != batch:
            raise FieldError(f"{name} has {rows} rows but {arrays[0][0].spec.name} has {batch}")
        arrays.append((bound, arr))
    x = np.empty((batch, plan.n_in))
    for bound, arr in arrays:
        x[:, bound.start : bound.stop] = arr
    return x, batched
