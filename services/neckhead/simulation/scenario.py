"""Scenarios: a scripted doll (the gaze target) and shoulder-base path, the input of every closed-loop run.

A scenario file (docs/architecture.md §4) is JSON::

    {"name": "level_doll_orbit", "duration_s": 20, "dt_s": 0.001,            # dt_s optional (physics step)
     "description": "...", "tags": ["level"],                               # optional
     "expect": {"expressions": [[t0_s, t1_s, "pleasure"], ...]},            # optional: dominant face expression
     "target": {"keys": [[t_s, x_m, y_m, z_m], ...]},                       # world frame, the doll
     "shoulders": {"keys": [[t_s, pitch_deg, roll_deg], ...]}}              # shoulder base tilt

An optional ``"tone": {"keys": [[t_s, tone], ...]}`` sets the muscle tone τ ∈ [0, 1] along the run (co-contraction
in the static optimum, `neckhead.biomech.tone`); without it the tone is 0 throughout.

An optional ``"base": {"keys": [[t_s, x_m, y_m, z_m], ...]}`` translates the shoulder base (the wagon: bumps,
braking, sway) in the world, each coordinate within ±MAX_BASE_TRAVEL_M; without it the base stays at the origin.
The doll's keys stay in the world frame, so a doll carried on the wagon moves with it; the rules below judge the
doll relative to the translated base (its eyes carried along).

Every path is interpolated linearly and held before the first and after the last key. Parsing is strict
(unknown keys, wrong types, non-finite numbers, duplicate keys are refused) and every error names the file and
the JSON path of the field. Beyond the format, a scenario must be physically sensible for the neck: the doll
never comes within 0.25 m of the eyes (inside the head), the shoulders stay within ±30°, and the doll's
direction relative to the tilted shoulder base, seen from the neutral eye midpoint, stays within the neck's
±50° of yaw and pitch (the training grid's range) at every 10 ms of the path.

Frames and angles are those of `neckhead.biomech.frames` (world x forward, y left, z up; the base's orientation
R = R_y(pitch) · R_x(roll)); a scenario file states them in degrees. The library (`scenario_names()`) keeps the
relative angles within ±42° (`LIBRARY_RANGE_DEG`), seen both from the neutral eye midpoint and from the eye
midpoint carried by the tilted base, so that the controller stays inside its training range with margin.
"""

from __future__ import annotations

import functools
import json
import math
import re
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from neckhead.biomech.frames import angles_between, base_to_world, directions, directions_angles, world_to_base
from neckhead.errors import NeckheadError
from neckhead.simulation.face import EXPRESSIONS

EYE_MIDPOINT_NEUTRAL_M: Final = np.array([0.0946, 0.0, 0.170])
"""Midpoint of the eyes of neck72 in the neutral posture (world frame, level shoulders): a constant, so that the
rules need no compiled model; the model's own value (`NeckModel.eye_midpoint_neutral_m`, z 0.1699) is within
0.2 mm (a test keeps it so), and the library was generated with these numbers."""
EYE_MIDPOINT_NEUTRAL_M.setflags(write=False)

TAGS: Final = ("level", "fixed_tilt", "varying_shoulders", "gaze_steps", "face", "pursuit", "wagon")
NAME_PATTERN: Final = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
MAX_DURATION_S: Final = 3600.0
DT_RANGE_S: Final = (0.0002, 0.005)
MIN_EYE_DISTANCE_M: Final = 0.25
"""Closer than this to the eye midpoint the doll would be inside the head."""
MAX_BASE_TRAVEL_M: Final = 50.0
"""Largest base translation along any world axis (a wagon ride, not a journey)."""
MAX_SHOULDER_DEG: Final = 35.0
"""Up to the `wide` grid's ±35° (issue 15 §3); the `paper` grid and the ±25° library stay inside ±25°."""
RELATIVE_RANGE_DEG: Final = 50.0
"""Yaw and pitch limit of the target relative to the shoulder base (the neck's range, the training grid)."""
LIBRARY_RANGE_DEG: Final = 42.0
"""The library's (and the training scenarios') stricter bound: the training range with margin."""
CHECK_RATE_HZ: Final = 100.0
STEP_RAMP_MAX_S: Final = 0.05
"""A gaze step is a ramp whose consecutive keys are at most this far apart (see `Scenario.gaze_steps_s`)."""
_TIME_EPS_S: Final = 1e-9

_TOP_KEYS: Final = (
    "name",
    "duration_s",
    "dt_s",
    "description",
    "tags",
    "expect",
    "target",
    "shoulders",
    "tone",
    "base",
)
_TOP_REQUIRED: Final = ("name", "duration_s", "target", "shoulders")


class ScenarioError(NeckheadError, ValueError):
    """Names the file and the field, e.g. "level_orbit.json: target.keys[3][0]: times must increase (2.0 after 2.5)"."""

    def __init__(self, detail: str, *, source: str = "", path: str = "") -> None:
        self.detail = detail
        self.source = source
        self.path = path
        super().__init__(": ".join(part for part in (source, path, detail) if part))

    def with_source(self, source: str) -> ScenarioError:
        return ScenarioError(self.detail, source=source, path=self.path)


def _fail(path: str, detail: str) -> ScenarioError:
    return ScenarioError(detail, path=path)


# --- geometry -------------------------------------------------------------------------------------------------


def interp_columns(t_s: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """(n, k − 1) each value column of `keys` (time first) at the times t_s (n,), linear and held at the ends.
    The loop asks several times a tick: the columns go straight into one array (np.column_stack's wrapper and
    copies cost more than the interpolation), the same np.interp values."""
    t = np.asarray(t_s)
    if t.ndim != 1:
        return np.column_stack([np.interp(t, keys[:, 0], keys[:, k]) for k in range(1, keys.shape[1])])
    out = np.empty((len(t), keys.shape[1] - 1))
    xp = keys[:, 0]
    for k in range(1, keys.shape[1]):
        out[:, k - 1] = np.interp(t, xp, keys[:, k])
    return out


def sample_times(
    duration_s: float,
    target_keys: np.ndarray,
    shoulder_keys: np.ndarray,
    rate_hz: float = CHECK_RATE_HZ,
    base_keys: np.ndarray | None = None,
) -> np.ndarray:
    grid = np.arange(0.0, duration_s + _TIME_EPS_S, 1.0 / rate_hz)
    keys = np.concatenate([target_keys[:, 0], shoulder_keys[:, 0]])
    if base_keys is not None:
        keys = np.concatenate([keys, base_keys[:, 0]])
    return np.union1d(np.minimum(grid, duration_s), keys[keys <= duration_s])


def relative_angles(
    target_keys: np.ndarray,
    shoulder_keys: np.ndarray,
    t: np.ndarray,
    eyes: Literal["neutral", "carried"] = "neutral",
    eye_m: np.ndarray = EYE_MIDPOINT_NEUTRAL_M,
    base_keys: np.ndarray | None = None,
) -> np.ndarray:
    """(n, 2) yaw, pitch (deg) of the doll relative to the base at times t, seen from the neutral eye midpoint
    `eye_m` (a model's own: `NeckModel.eye_midpoint_neutral_m`) or from it carried by the tilted base; with
    `base_keys`, from the eyes carried by the base's translation too."""
    sh = np.radians(interp_columns(t, shoulder_keys))
    eye = np.broadcast_to(np.asarray(eye_m, dtype=np.float64), (len(t), 3))
    if eyes == "carried":
        eye = base_to_world(eye, sh[:, 0], sh[:, 1])
    elif eyes != "neutral":
        raise ValueError(f"eyes must be 'neutral' or 'carried', got {eyes!r}")
    target = interp_columns(t, target_keys)
    if base_keys is not None:
        target = target - interp_columns(t, base_keys)
    yaw, pitch = directions_angles(world_to_base(target - eye, sh[:, 0], sh[:, 1]))
    return np.column_stack([np.degrees(yaw), np.degrees(pitch)])


def find_gaze_steps(keys: np.ndarray, eye_m: np.ndarray, threshold_deg: float) -> tuple[float, ...]:
    if len(keys) < 2:
        return ()
    dirs = keys[:, 1:] - eye_m.reshape(1, 3)
    dt = np.diff(keys[:, 0])
    turn = np.degrees(angles_between(dirs[:-1], dirs[1:]))
    fast = (dt <= STEP_RAMP_MAX_S + _TIME_EPS_S) & (turn * STEP_RAMP_MAX_S >= threshold_deg * dt)
    steps: list[float] = []
    i = 0
    while i < len(fast):
        if not fast[i]:
            i += 1
            continue
        j = i  # the ramp: intervals i..j, keys i..j+1
        while j + 1 < len(fast) and fast[j + 1]:
            j += 1
        if float(np.degrees(angles_between(dirs[i : i + 1], dirs[j + 1 : j + 2]))[0]) >= threshold_deg:
            steps.append(float(keys[i, 0]))
        i = j + 1
    return tuple(steps)


# --- the scenario ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario (construction validates, so every Scenario obeys the rules of the module docstring)."""

    name: str
    duration_s: float
    target_keys: np.ndarray
    """(n, 4) float64: t_s, x_m, y_m, z_m (world frame, the doll), n >= 1; read-only."""
    shoulder_keys: np.ndarray
    """(m, 3) float64: t_s, pitch_deg, roll_deg, m >= 1; read-only."""
    dt_s: float | None = None
    """Physics step override (the scenario format of docs/architecture.md §4: optional "dt_s")."""
    description: str = ""
    tags: tuple[str, ...] = ()
    expect_expressions: tuple[tuple[float, float, str], ...] = ()
    """(t0_s, t1_s, expression): the dominant face expression expected in that window."""
    tone_keys: np.ndarray | None = None
    """(k, 2) float64: t_s, tone in [0, 1] (muscle tone, `neckhead.biomech.tone`); None: tone 0 throughout."""
    base_keys: np.ndarray | None = None
    """(b, 4) float64: t_s, x_m, y_m, z_m, the base's translation (the wagon); None: at the origin throughout."""

    def __post_init__(self) -> None:
        target = np.array(self.target_keys, dtype=np.float64)
        shoulders = np.array(self.shoulder_keys, dtype=np.float64)
        target.setflags(write=False)
        shoulders.setflags(write=False)
        object.__setattr__(self, "target_keys", target)
        object.__setattr__(self, "shoulder_keys", shoulders)
        if self.tone_keys is not None:
            tone = np.array(self.tone_keys, dtype=np.float64)
            tone.setflags(write=False)
            object.__setattr__(self, "tone_keys", tone)
        if self.base_keys is not None:
            wagon = np.array(self.base_keys, dtype=np.float64)
            wagon.setflags(write=False)
            object.__setattr__(self, "base_keys", wagon)
        object.__setattr__(self, "duration_s", float(self.duration_s))
        if self.dt_s is not None:
            object.__setattr__(self, "dt_s", float(self.dt_s))
        object.__setattr__(self, "tags", tuple(self.tags))
        object.__setattr__(
            self, "expect_expressions", tuple((float(a), float(b), str(e)) for a, b, e in self.expect_expressions)
        )
        try:
            _validate(self)
        except ScenarioError as exc:
            raise exc.with_source(f"scenario {self.name!r}") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return (
            (self.name, self.duration_s, self.dt_s, self.description, self.tags, self.expect_expressions)
            == (other.name, other.duration_s, other.dt_s, other.description, other.tags, other.expect_expressions)
            and np.array_equal(self.target_keys, other.target_keys)
            and np.array_equal(self.shoulder_keys, other.shoulder_keys)
            and _same_optional(self.tone_keys, other.tone_keys)
            and _same_optional(self.base_keys, other.base_keys)
        )

    def __hash__(self) -> int:
        return hash(
            (
                self.name,
                self.duration_s,
                self.dt_s,
                self.description,
                self.tags,
                self.expect_expressions,
                self.target_keys.tobytes(),
                self.shoulder_keys.tobytes(),
                None if self.tone_keys is None else self.tone_keys.tobytes(),
                None if self.base_keys is None else self.base_keys.tobytes(),
            )
        )

    def __repr__(self) -> str:
        return (
            f"Scenario(name={self.name!r}, duration_s={self.duration_s:g}, target_keys={len(self.target_keys)}, "
            f"shoulder_keys={len(self.shoulder_keys)}, dt_s={self.dt_s}, tags={self.tags})"
        )

    def target_m(self, t_s: float) -> np.ndarray:
        """The doll's position (3,) at t_s: linear between keys, held before the first and after the last."""
        return np.asarray(self.target_path_m(np.array([float(t_s)]))[0])

    def target_path_m(self, t_s: np.ndarray) -> np.ndarray:
        """The doll's positions (n, 3) at the times t_s (n,)."""
        return interp_columns(np.asarray(t_s, dtype=np.float64), self.target_keys)

    def shoulders_rad(self, t_s: float) -> tuple[float, float]:
        """(pitch_rad, roll_rad) of the shoulder base at t_s (linear interpolation of the degree keys)."""
        pitch, roll = self.shoulders_path_rad(np.array([float(t_s)]))[0]
        return float(pitch), float(roll)

    def shoulders_path_rad(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 2) pitch_rad, roll_rad at the times t_s (n,)."""
        return np.asarray(np.radians(interp_columns(np.asarray(t_s, dtype=np.float64), self.shoulder_keys)))

    def tone(self, t_s: float) -> float:
        """The muscle tone τ at t_s (0 when the scenario sets none)."""
        return float(self.tone_path(np.array([float(t_s)]))[0])

    def tone_path(self, t_s: np.ndarray) -> np.ndarray:
        """(n,) tone at the times t_s (n,): linear between keys, held outside them; zeros without tone keys."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.tone_keys is None:
            return np.zeros(len(t))
        return np.asarray(np.interp(t, self.tone_keys[:, 0], self.tone_keys[:, 1]))

    def base_path_m(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) the base's translation (the wagon) at the times t_s (n,); zeros without base keys."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.base_keys is None:
            return np.zeros((len(t), 3))
        return interp_columns(t, self.base_keys)

    def sample_times_s(self, rate_hz: float = CHECK_RATE_HZ) -> np.ndarray:
        """Times 0, 1/rate, ... up to duration_s, plus every key time (where a linear path turns)."""
        return sample_times(self.duration_s, self.target_keys, self.shoulder_keys, rate_hz, self.base_keys)

    def relative_angles_deg(
        self,
        t_s: np.ndarray,
        eyes: Literal["neutral", "carried"] = "neutral",
        eye_m: np.ndarray = EYE_MIDPOINT_NEUTRAL_M,
    ) -> np.ndarray:
        """(n, 2) yaw, pitch (deg) of the doll relative to the shoulder base, seen from the eye midpoint.

        "neutral": from eye_m, the neutral eye midpoint (EYE_MIDPOINT_NEUTRAL_M: the validation rule); "carried":
        from it carried by the tilted base (where the eyes are when the neck is straight on a tilted base).
        """
        return relative_angles(
            self.target_keys, self.shoulder_keys, np.asarray(t_s, dtype=np.float64), eyes, eye_m, self.base_keys
        )

    def gaze_steps_s(
        self, eye_m: np.ndarray = EYE_MIDPOINT_NEUTRAL_M, threshold_deg: float = 20.0
    ) -> tuple[float, ...]:
        """Start times of the gaze steps: the events whose settle time the evaluation measures.

        A step is a ramp of consecutive target keys, each at most STEP_RAMP_MAX_S after the previous, that turn
        the direction seen from eye_m at a rate of at least threshold_deg per STEP_RAMP_MAX_S (a jump of
        threshold_deg within 50 ms, e.g. two keys 1 ms apart), and over which the direction turns by at least
        threshold_deg in all. Smooth paths never come near that rate (the library's orbits: < 30°/s).
        """
        return find_gaze_steps(self.target_keys, np.asarray(eye_m, dtype=np.float64), threshold_deg)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (parse_scenario(s.to_dict()) == s)."""
        out: dict[str, Any] = {"name": self.name, "duration_s": self.duration_s}
        if self.dt_s is not None:
            out["dt_s"] = self.dt_s
        if self.description:
            out["description"] = self.description
        if self.tags:
            out["tags"] = list(self.tags)
        if self.expect_expressions:
            out["expect"] = {"expressions": [[a, b, e] for a, b, e in self.expect_expressions]}
        out["target"] = {"keys": self.target_keys.tolist()}
        out["shoulders"] = {"keys": self.shoulder_keys.tolist()}
        if self.tone_keys is not None:
            out["tone"] = {"keys": self.tone_keys.tolist()}
        if self.base_keys is not None:
            out["base"] = {"keys": self.base_keys.tolist()}
        return out


def dumps_scenario(scenario: Scenario) -> str:
    """The scenario as JSON text, one key per line (how the library files are written)."""
    d = scenario.to_dict()
    head = {k: v for k, v in d.items() if k not in ("target", "shoulders", "tone", "base")}
    lines = ["{"] + [f"  {json.dumps(k)}: {json.dumps(v, ensure_ascii=False)}," for k, v in head.items()]
    sections = [k for k in ("target", "shoulders", "tone", "base") if k in d]
    for section in sections:
        rows = [json.dumps(row) for row in d[section]["keys"]]
        lines.append(f'  "{section}": {{"keys": [')
        lines += [f"    {row}," for row in rows[:-1]] + [f"    {rows[-1]}"]
        lines.append("  ]}" if section == sections[-1] else "  ]},")
    return "\n".join([*lines, "}", ""])


# --- validation of a constructed scenario (shared by parse_scenario and Scenario.__post_init__) ------------------


def _validate(s: Scenario) -> None:
    if not isinstance(s.name, str) or not NAME_PATTERN.fullmatch(s.name):
        raise _fail("name", f"{s.name!r} must match {NAME_PATTERN.pattern} (lower case, digits, _ and -)")
    if not math.isfinite(s.duration_s) or not 0.0 < s.duration_s <= MAX_DURATION_S:
        raise _fail("duration_s", f"must be in (0, {MAX_DURATION_S:g}] s, got {s.duration_s:g}")
    if s.dt_s is not None and not (math.isfinite(s.dt_s) and DT_RANGE_S[0] <= s.dt_s <= DT_RANGE_S[1]):
        raise _fail("dt_s", f"must be in [{DT_RANGE_S[0]:g}, {DT_RANGE_S[1]:g}] s, got {s.dt_s:g}")
    if not isinstance(s.description, str):
        raise _fail("description", f"must be a string, got {type(s.description).__name__}")
    for i, tag in enumerate(s.tags):
        if tag not in TAGS:
            raise _fail(f"tags[{i}]", f"unknown tag {tag!r} (known: {', '.join(TAGS)})")
        if tag in s.tags[:i]:
            raise _fail(f"tags[{i}]", f"duplicate tag {tag!r}")
    _validate_keys(s.target_keys, "target.keys", 4, s.duration_s)
    _validate_keys(s.shoulder_keys, "shoulders.keys", 3, s.duration_s)
    over = np.argwhere(np.abs(s.shoulder_keys[:, 1:]) > MAX_SHOULDER_DEG)
    if over.size:
        i, col = int(over[0][0]), int(over[0][1]) + 1
        raise _fail(
            f"shoulders.keys[{i}][{col}]",
            f"shoulder {('pitch', 'roll')[col - 1]} {s.shoulder_keys[i, col]:g}° is beyond ±{MAX_SHOULDER_DEG:g}°",
        )
    _validate_tone(s.tone_keys, s.duration_s)
    _validate_base(s)
    _validate_head_clearance(s.target_keys)
    _validate_expect(s)
    _validate_relative_range(s)


def _validate_keys(keys: np.ndarray, path: str, width: int, duration_s: float) -> None:
    if keys.ndim != 2 or keys.shape[0] < 1 or keys.shape[1] != width:
        raise _fail(path, f"must be a non-empty list of rows of {width} numbers, got shape {keys.shape}")
    bad = np.argwhere(~np.isfinite(keys))
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise _fail(f"{path}[{i}][{j}]", f"must be a finite number, got {keys[i, j]}")
    t = keys[:, 0]
    if t[0] < 0.0:
        raise _fail(f"{path}[0][0]", f"the first key's time must be >= 0, got {t[0]:g}")
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        i = int(back[0]) + 1
        raise _fail(f"{path}[{i}][0]", f"times must increase ({t[i]:g} after {t[i - 1]:g})")
    if t[-1] > duration_s + _TIME_EPS_S:
        i = int(np.flatnonzero(t > duration_s + _TIME_EPS_S)[0])
        raise _fail(f"{path}[{i}][0]", f"time {t[i]:g} is beyond duration_s {duration_s:g}")


def _validate_tone(keys: np.ndarray | None, duration_s: float) -> None:
    """tone.keys: rows [t_s, tone], times increasing within the run, every tone in [0, 1]."""
    if keys is None:
        return
    _validate_keys(keys, "tone.keys", 2, duration_s)
    bad = np.flatnonzero((keys[:, 1] < 0.0) | (keys[:, 1] > 1.0))
    if bad.size:
        i = int(bad[0])
        raise _fail(f"tone.keys[{i}][1]", f"tone must be in [0, 1], got {keys[i, 1]:g}")


def _validate_base(s: Scenario) -> None:
    """base.keys: rows [t_s, x_m, y_m, z_m] within ±MAX_BASE_TRAVEL_M, and the doll clear of the head carried by the
    wagon at every CHECK_RATE_HZ sample (the key check below judges the doll against the eyes at the origin)."""
    keys = s.base_keys
    if keys is None:
        return
    _validate_keys(keys, "base.keys", 4, s.duration_s)
    far = np.argwhere(np.abs(keys[:, 1:]) > MAX_BASE_TRAVEL_M)
    if far.size:
        i, col = int(far[0][0]), int(far[0][1]) + 1
        raise _fail(
            f"base.keys[{i}][{col}]",
            f"base {'xyz'[col - 1]} {keys[i, col]:g} m is beyond ±{MAX_BASE_TRAVEL_M:g} m",
        )
    t = s.sample_times_s()
    dist = np.linalg.norm(s.target_path_m(t) - s.base_path_m(t) - EYE_MIDPOINT_NEUTRAL_M, axis=1)
    close = np.flatnonzero(dist < MIN_EYE_DISTANCE_M)
    if close.size:
        i = int(close[0])
        raise _fail(
            "base.keys",
            f"at t={t[i]:.2f} s the target is {dist[i]:.3f} m from the eye midpoint carried by the base, inside "
            f"the head (targets must stay >= {MIN_EYE_DISTANCE_M:g} m away)",
        )


def _same_optional(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def _validate_head_clearance(keys: np.ndarray) -> None:
    """Every key and every segment between keys stays MIN_EYE_DISTANCE_M from the neutral eye midpoint."""
    p = keys[:, 1:]
    eye = EYE_MIDPOINT_NEUTRAL_M
    dist = np.linalg.norm(p - eye, axis=1)
    close = np.flatnonzero(dist < MIN_EYE_DISTANCE_M)
    if close.size:
        i = int(close[0])
        raise _fail(
            f"target.keys[{i}]",
            f"the target ({', '.join(f'{v:g}' for v in p[i])}) m is {dist[i]:.3f} m "
            f"from the eye midpoint, inside the head (targets must stay >= {MIN_EYE_DISTANCE_M:g} m away)",
        )
    if len(p) < 2:
        return
    a, b = p[:-1], p[1:]
    ab = b - a
    length2 = np.sum(ab * ab, axis=1)
    u = np.clip(np.sum((eye - a) * ab, axis=1) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    seg = np.linalg.norm(a + u[:, None] * ab - eye, axis=1)
    close = np.flatnonzero(seg < MIN_EYE_DISTANCE_M)
    if close.size:
        i = int(close[0])
        t = keys[i, 0] + u[i] * (keys[i + 1, 0] - keys[i, 0])
        raise _fail(
            f"target.keys[{i}..{i + 1}]",
            f"the path between these keys passes {seg[i]:.3f} m from the eye "
            f"midpoint at t={t:.3f} s, inside the head (targets must stay >= {MIN_EYE_DISTANCE_M:g} m away)",
        )


def _validate_expect(s: Scenario) -> None:
    windows = s.expect_expressions
    for i, (t0, t1, expression) in enumerate(windows):
        path = f"expect.expressions[{i}]"
        if not (math.isfinite(t0) and math.isfinite(t1)):
            raise _fail(path, f"window times must be finite, got [{t0}, {t1}]")
        if not t0 < t1:
            raise _fail(path, f"the window must have t0 < t1, got [{t0:g}, {t1:g}]")
        if t0 < 0.0:
            raise _fail(f"{path}[0]", f"{t0:g} is before the start (0 s)")
        if t1 > s.duration_s + _TIME_EPS_S:
            raise _fail(f"{path}[1]", f"{t1:g} is beyond duration_s {s.duration_s:g}")
        if expression not in EXPRESSIONS:
            raise _fail(f"{path}[2]", f"unknown expression {expression!r} (known: {', '.join(EXPRESSIONS)})")
        for k, (u0, u1, _) in enumerate(windows[:i]):
            if t0 < u1 and u0 < t1:
                raise _fail(path, f"window [{t0:g}, {t1:g}] overlaps expect.expressions[{k}] [{u0:g}, {u1:g}]")


def _validate_relative_range(s: Scenario) -> None:
    t = s.sample_times_s()
    angles = s.relative_angles_deg(t)
    excess = np.abs(angles) - RELATIVE_RANGE_DEG
    over = np.flatnonzero(np.max(excess, axis=1) > 0.0)
    if not over.size:
        return
    i = int(over[0])
    axis = int(np.argmax(excess[i]))
    worst = int(np.argmax(np.max(excess, axis=1)))
    waxis = int(np.argmax(excess[worst]))
    label = ("yaw", "pitch")
    k = int(np.searchsorted(s.target_keys[:, 0], t[i], side="right")) - 1
    on_key = k >= 0 and s.target_keys[k, 0] == t[i]
    if k < 0:
        path = "target.keys[0]"
    elif on_key or k == len(s.target_keys) - 1:
        path = f"target.keys[{k}]"
    else:
        path = f"target.keys[{k}..{k + 1}]"
    pitch_deg, roll_deg = np.degrees(s.shoulders_path_rad(t[i : i + 1])[0])
    raise _fail(
        path,
        f"at t={t[i]:.2f} s the target is at {label[axis]} {angles[i, axis]:.1f}° relative to the "
        f"shoulder base (pitch {pitch_deg:.1f}°, roll {roll_deg:.1f}°), seen from the eyes: "
        f"{excess[i, axis]:.1f}° beyond the neck's ±{RELATIVE_RANGE_DEG:g}° "
        f"(worst: {label[waxis]} {angles[worst, waxis]:.1f}° at t={t[worst]:.2f} s)",
    )


# --- parsing --------------------------------------------------------------------------------------------------


class _NonFinite:
    """What json.loads makes of NaN / Infinity, so that the validator can say where it was."""

    def __init__(self, literal: str) -> None:
        self.literal = literal


class _DuplicateKeys(dict[str, Any]):
    """A JSON object that repeated a key (json keeps the last silently; we refuse it)."""

    def __init__(self, pairs: list[tuple[str, Any]], duplicates: list[str]) -> None:
        super().__init__(pairs)
        self.duplicates = duplicates


def _object_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: set[str] = set()
    duplicates: list[str] = []
    for key, _ in pairs:
        if key in seen:
            duplicates.append(key)
        seen.add(key)
    return _DuplicateKeys(pairs, duplicates) if duplicates else dict(pairs)


def _describe(value: Any) -> str:
    if isinstance(value, _NonFinite):
        return value.literal
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"a string ({value[:40]!r})"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return repr(value)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _object(value: Any, path: str, allowed: tuple[str, ...], required: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        what = path or "the scenario"
        raise _fail(path, f"{what} must be a JSON object, got {_describe(value)}")
    if isinstance(value, _DuplicateKeys):
        raise _fail(_join(path, value.duplicates[0]), "duplicate key")
    for key in value:
        if key not in allowed:
            raise _fail(_join(path, str(key)), f"unknown key (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in value:
            raise _fail(_join(path, key), "missing (required)")
    return value


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, f"must be a number, got {_describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise _fail(path, f"must be a finite number, got {value}") from None
    if not math.isfinite(x):
        raise _fail(path, f"must be a finite number, got {value}")
    return x


def _string(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise _fail(path, f"must be a string, got {_describe(value)}")
    return value


def _list(value: Any, path: str) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(path, f"must be an array, got {_describe(value)}")
    return value


def _keys(value: Any, path: str, width: int, columns: str) -> np.ndarray:
    section = _object(value, path, ("keys",), ("keys",))
    rows = _list(section["keys"], f"{path}.keys")
    if not rows:
        raise _fail(f"{path}.keys", f"must have at least one key [{columns}]")
    out = np.empty((len(rows), width))
    for i, row in enumerate(rows):
        rpath = f"{path}.keys[{i}]"
        if not isinstance(row, list) or len(row) != width:
            got = f"{len(row)} values" if isinstance(row, list) else _describe(row)
            raise _fail(rpath, f"must be [{columns}] ({width} numbers), got {got}")
        for j, v in enumerate(row):
            out[i, j] = _number(v, f"{rpath}[{j}]")
    return out


def parse_scenario(obj: Any, source: str = "<scenario>") -> Scenario:
    """A Scenario from its decoded JSON form; ScenarioError naming source and field when anything is wrong."""
    try:
        top = _object(obj, "", _TOP_KEYS, _TOP_REQUIRED)
        name = _string(top["name"], "name")
        duration_s = _number(top["duration_s"], "duration_s")
        dt_s = _number(top["dt_s"], "dt_s") if "dt_s" in top else None
        description = _string(top["description"], "description") if "description" in top else ""
        tags = tuple(_string(v, f"tags[{i}]") for i, v in enumerate(_list(top.get("tags", []), "tags")))
        expect: list[tuple[float, float, str]] = []
        if "expect" in top:
            windows = _list(
                _object(top["expect"], "expect", ("expressions",), ("expressions",))["expressions"],
                "expect.expressions",
            )
            for i, w in enumerate(windows):
                wpath = f"expect.expressions[{i}]"
                if not isinstance(w, list) or len(w) != 3:
                    got = f"{len(w)} values" if isinstance(w, list) else _describe(w)
                    raise _fail(wpath, f"must be [t0_s, t1_s, expression], got {got}")
                expect.append(
                    (_number(w[0], f"{wpath}[0]"), _number(w[1], f"{wpath}[1]"), _string(w[2], f"{wpath}[2]"))
                )
        target = _keys(top["target"], "target", 4, "t_s, x_m, y_m, z_m")
        shoulders = _keys(top["shoulders"], "shoulders", 3, "t_s, pitch_deg, roll_deg")
        tone = _keys(top["tone"], "tone", 2, "t_s, tone") if "tone" in top else None
        wagon = _keys(top["base"], "base", 4, "t_s, x_m, y_m, z_m") if "base" in top else None
        return Scenario(
            name=name,
            duration_s=duration_s,
            target_keys=target,
            shoulder_keys=shoulders,
            dt_s=dt_s,
            description=description,
            tags=tags,
            expect_expressions=tuple(expect),
            tone_keys=tone,
            base_keys=wagon,
        )
    except ScenarioError as exc:
        raise exc.with_source(source) from None


def _reject_constant(literal: str) -> _NonFinite:
    return _NonFinite(literal)


def loads_scenario(text: str, source: str = "<scenario>") -> Scenario:
    """Parse scenario JSON text (NaN, Infinity and duplicate keys, which json accepts, are refused)."""
    try:
        obj = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_object_pairs)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", source=source
        ) from None
    return parse_scenario(obj, source)


def _read(path: Path, source: str) -> Scenario:
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", source=source) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", source=source) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", source=source) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror}", source=source) from None
    return loads_scenario(text, source)


# --- the library ----------------------------------------------------------------------------------------------


@functools.cache
def _library() -> dict[str, Scenario]:
    folder = resources.files("neckhead.simulation") / "scenarios"
    out: dict[str, Scenario] = {}
    entries = [e for e in folder.iterdir() if e.name.endswith(".json")] if folder.is_dir() else []
    if not entries:
        raise ScenarioError(
            "no scenario files: the package data simulation/scenarios/*.json is missing from this installation",
            source=str(folder),
        )
    for entry in entries:
        stem = entry.name[: -len(".json")]
        try:
            text = entry.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", source=entry.name) from None
        scenario = loads_scenario(text, entry.name)
        if scenario.name != stem:
            raise ScenarioError(f"{scenario.name!r} differs from the file name", source=entry.name, path="name")
        out[stem] = scenario
    return dict(sorted(out.items()))


def scale_scenario(scenario: Scenario, factor: float, eye_m: np.ndarray = EYE_MIDPOINT_NEUTRAL_M) -> Scenario:
    """The scenario shrunk into a model's smaller range (a registered model's `ModelRange.scenario_factor`).

    Each doll key's direction from the neutral eye midpoint (yaw and pitch in the world) and each shoulder tilt
    are multiplied by `factor`, the doll's distance kept, and the path re-centred on `eye_m`, the model's own eye
    midpoint (`NeckModel.eye_midpoint_neutral_m`: a third-party model's head may sit far from neck72's). So the
    doll's directions relative to the base shrink by about `factor`, and so do its gaze steps. The name and tags
    stay (reports compare the same scenario across models); the description says it was scaled.
    """
    if not (math.isfinite(factor) and 0.0 < factor <= 1.0):
        raise ValueError(f"scenario range factor must be in (0, 1], got {factor}")
    eye = np.asarray(eye_m, dtype=np.float64).reshape(3)
    if factor == 1.0 and np.array_equal(eye, EYE_MIDPOINT_NEUTRAL_M):
        return scenario
    wagon = scenario.base_path_m(scenario.target_keys[:, 0])  # a doll carried on the wagon is scaled about its eyes
    rel = scenario.target_keys[:, 1:] - wagon - EYE_MIDPOINT_NEUTRAL_M
    yaw, pitch = directions_angles(rel)
    target = wagon + eye + directions(factor * yaw, factor * pitch) * np.linalg.norm(rel, axis=1, keepdims=True)
    shoulders = np.column_stack([scenario.shoulder_keys[:, :1], factor * scenario.shoulder_keys[:, 1:]])
    note = f" Scaled by {factor:g} about the model's eye midpoint ({', '.join(f'{v:.3f}' for v in eye)} m)."
    return replace(
        scenario,
        target_keys=np.column_stack([scenario.target_keys[:, :1], target]),
        shoulder_keys=shoulders,
        description=scenario.description + note,
    )


def scenario_names() -> tuple[str, ...]:
    """Names of the library scenarios, sorted."""
    return tuple(_library())


def library_scenarios() -> tuple[Scenario, ...]:
    """Every library scenario, in the order of scenario_names()."""
    return tuple(_library().values())


def load_scenario(ref: str | Path) -> Scenario:
    """A scenario from a path to a .json file, or the name of a library scenario."""
    text = str(ref)
    if not isinstance(ref, Path):
        library = _library()
        if text in library:
            return library[text]
        if not (text.endswith(".json") or "/" in text or "\\" in text or Path(text).is_file()):
            raise ScenarioError(
                f"unknown scenario {text!r}: not a file, nor one of the library's ({', '.join(library)})"
            )
    return _read(Path(text), text)
