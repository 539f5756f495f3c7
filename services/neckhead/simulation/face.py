"""Facial expression from the doll's motion: awe when it rises above the head, anger when it is shaken, pleasure
when it is held calmly at eye level (docs/architecture.md §3), as blend weights that sum to 1.

Each control tick the estimator sees only the doll's position and the eyes' midpoint (world frame, metres) and
keeps its own short history of the doll. That history is resampled on a fixed 20 ms grid before it is
differentiated (finite differences), so the figures do not depend on the control rate (50–200 Hz give the
same expressions). Raw scores in [0, 1]:

* awe       ramps from 0 at `awe_onset_deg` to 1 at `awe_elevation_deg` of the doll's elevation above the eye line;
* anger     ramps from 0 at half `shake_accel_m_per_s2` to 1 at it, on the doll's RMS acceleration over the
              window, each sample capped at 1.5 × the threshold first: one jolt (a start, a stop, the kink of a
              scripted path) then cannot read as shaking, only sustained acceleration can;
* pleasure  = at eye level (1 within ±`eye_level_band_deg`, 0 beyond twice that) × calm (1 up to half
              `calm_speed_m_per_s` of RMS speed over the window, 0 from it);
* neutral   = 1 − the largest of the others.

They are normalized to sum 1 and low-pass filtered (first order, `smoothing_s`); a convex blend of two
distributions is a distribution, so the weights always sum to 1. A doll that moves faster than
`jump_speed_m_per_s` between two ticks has teleported (a scripted gaze step, a reset): the history restarts
there, so a doll that is still again right after the jump counts as calm at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Final

import numpy as np

from neckhead.biomech.frames import direction_angles

EXPRESSIONS: Final = ("neutral", "awe", "anger", "pleasure")
"""The face's blend shapes, in the order of `FaceExpression.weights` (ties in `dominant` go to the first)."""
_ACCEL_CAP: Final = 1.5
"""Each acceleration sample counts at most this many shake thresholds (see the module docstring)."""


@dataclass(frozen=True)
class FaceSettings:
    """Thresholds of the expression estimator (how they combine: the module docstring).

    The shaking threshold separates a doll shaken ±4 cm at 4–5 Hz (RMS acceleration 18–28 m/s², capped 7.3)
    from the library's smooth orbits (< 0.5 m/s² RMS, kinks of the linear interpolation between keys
    included) with a wide margin on both sides. One jolt of any size (a gaze step, a start or a stop) touches
    at most two of the window's 24 acceleration samples: capped, ≤ 2.2 m/s², below the onset (2.5).
    """

    awe_onset_deg: float = 20.0
    """Doll elevation above the eye line (seen from the eyes, world frame) where awe begins."""
    awe_elevation_deg: float = 30.0
    """Elevation where awe saturates (1)."""
    eye_level_band_deg: float = 10.0
    """Within ±this elevation the doll is at eye level; the at-eye-level factor falls to 0 at twice it."""
    calm_speed_m_per_s: float = 0.1
    """RMS speed over the window from which the doll is no longer held calmly (calm is full up to half of it)."""
    shake_window_s: float = 0.5
    """History over which speed and acceleration are taken (RMS)."""
    shake_accel_m_per_s2: float = 5.0
    """RMS acceleration over the window at which anger saturates; it begins at half of it (samples capped at 1.5×)."""
    smoothing_s: float = 0.3
    """First-order time constant of the blend weights (0: no smoothing)."""
    jump_speed_m_per_s: float = 8.0
    """A tick-to-tick doll speed above this is a teleport, not motion: the history restarts."""
    resample_s: float = 0.02
    """Grid step of the resampled history that is differentiated (independent of the control rate)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"FaceSettings.{f.name} must be a finite number, got {value!r}")
            if f.name == "smoothing_s":
                if value < 0:
                    raise ValueError(f"FaceSettings.smoothing_s must be >= 0, got {value}")
            elif value <= 0:
                raise ValueError(f"FaceSettings.{f.name} must be > 0, got {value}")
        if not self.awe_onset_deg < self.awe_elevation_deg <= 90.0:
            raise ValueError(
                f"FaceSettings: need awe_onset_deg < awe_elevation_deg <= 90, got "
                f"{self.awe_onset_deg} and {self.awe_elevation_deg}"
            )
        if 2.0 * self.eye_level_band_deg > 90.0:
            raise ValueError(f"FaceSettings.eye_level_band_deg must be <= 45, got {self.eye_level_band_deg}")
        if self.resample_s * 2.0 > self.shake_window_s:
            raise ValueError(
                f"FaceSettings.resample_s ({self.resample_s}) must be at most half of shake_window_s "
                f"({self.shake_window_s}) to take an acceleration"
            )


def _ramp(x: float, lo: float, hi: float) -> float:
    """0 at or below lo, 1 at or above hi, linear between."""
    return min(1.0, max(0.0, (x - lo) / (hi - lo)))


def _point(value: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(value, dtype=np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"{what} must be a finite 3-vector (world frame, m), got {value!r}")
    return p


class FaceExpression:
    """Blend weights of the face, updated every control tick from the doll's position (see the module docstring)."""

    def __init__(self, settings: FaceSettings | None = None, *, history_rows: int = 64) -> None:
        """`history_rows`: the doll history's first allocation (it grows as the window needs; 0.5 s at 100 Hz
        holds ~53 rows)."""
        self.settings = settings or FaceSettings()
        # the doll's history: rows start..end of preallocated arrays (a deque of tuples cost an array build of
        # every row each tick); compacted to the front when the end is reached, grown when the window needs more
        rows = max(4, int(history_rows))
        self._times = np.zeros(rows)
        self._points = np.zeros((rows, 3))
        self._start = self._end = 0
        self._weights = np.zeros(len(EXPRESSIONS))
        self._features: dict[str, float] = {}
        self._last_t: float | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the doll's history; the face returns to neutral."""
        self._start = self._end = 0
        self._weights = np.zeros(len(EXPRESSIONS))
        self._weights[0] = 1.0
        self._features = {"elevation_deg": 0.0, "speed_rms_m_per_s": 0.0, "accel_rms_m_per_s2": 0.0}
        self._last_t = None

    def update(self, t_s: float, target_m: np.ndarray, eye_m: np.ndarray) -> dict[str, float]:
        """Advance to time t_s (strictly after the previous call) with the doll at target_m; the new weights."""
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if self._last_t is not None and not t > self._last_t:
            raise ValueError(f"t_s must increase strictly: {t} after {self._last_t}")
        p = _point(target_m, "target_m")
        e = _point(eye_m, "eye_m")
        s = self.settings
        if self._end > self._start:
            last = self._end - 1
            t_prev, p_prev = float(self._times[last]), self._points[last]
            if float(np.linalg.norm(p - p_prev)) > s.jump_speed_m_per_s * (t - t_prev):
                self._start = self._end = 0
        self._append(t, p)
        keep_from = t - s.shake_window_s - s.resample_s
        times = self._times
        while self._end - self._start > 2 and times[self._start + 1] <= keep_from:
            self._start += 1

        speed_rms, accel_rms = self._motion(t)
        d = p - e
        elevation_deg = math.degrees(direction_angles(d)[1])
        awe = _ramp(elevation_deg, s.awe_onset_deg, s.awe_elevation_deg)
        anger = _ramp(accel_rms, 0.5 * s.shake_accel_m_per_s2, s.shake_accel_m_per_s2)
        level = 1.0 - _ramp(abs(elevation_deg), s.eye_level_band_deg, 2.0 * s.eye_level_band_deg)
        calm = 1.0 - _ramp(speed_rms, 0.5 * s.calm_speed_m_per_s, s.calm_speed_m_per_s)
        pleasure = level * calm
        raw = np.array([1.0 - max(awe, anger, pleasure), awe, anger, pleasure])
        raw /= raw.sum()  # >= 1: neutral is 1 - max(others), so the sum is at least 1

        dt = t - self._last_t if self._last_t is not None else 0.0
        alpha = 1.0 if s.smoothing_s == 0.0 else 1.0 - math.exp(-dt / s.smoothing_s)
        w = self._weights + alpha * (raw - self._weights)
        self._weights = w / w.sum()
        self._last_t = t
        self._features = {
            "elevation_deg": elevation_deg,
            "speed_rms_m_per_s": speed_rms,
            "accel_rms_m_per_s2": accel_rms,
        }
        return self.weights

    def _append(self, t: float, p: np.ndarray) -> None:
        if self._end == len(self._times):
            rows = self._end - self._start
            if rows * 2 > len(self._times):  # more than half full: grow
                self._times = np.concatenate([self._times, np.zeros(len(self._times))])
                self._points = np.concatenate([self._points, np.zeros_like(self._points)])
            self._times[:rows] = self._times[self._start : self._end]
            self._points[:rows] = self._points[self._start : self._end]
            self._start, self._end = 0, rows
        self._times[self._end] = t
        self._points[self._end] = p
        self._end += 1

    def _motion(self, t: float) -> tuple[float, float]:
        """RMS speed and capped RMS acceleration of the doll over the window, from the resampled history."""
        s = self.settings
        t0 = max(float(self._times[self._start]), t - s.shake_window_s)
        n = math.floor((t - t0) / s.resample_s + 1e-9)
        if n < 1:
            return 0.0, 0.0
        times = self._times[self._start : self._end]
        points = self._points[self._start : self._end]
        grid = t - s.resample_s * np.arange(n, -1, -1)
        # the ufuncs that np.column_stack, np.diff, np.sum, np.mean and np.linalg.norm(axis=1) call, without their
        # Python wrappers (a dozen µs a tick): the same operations in the same order, so the same floats
        resampled = np.empty((n + 1, 3))
        for k in range(3):
            resampled[:, k] = np.interp(grid, times, points[:, k])
        velocity = (resampled[1:] - resampled[:-1]) / s.resample_s
        speed_rms = math.sqrt(float(np.add.reduce(np.add.reduce(velocity**2, axis=1))) / n)
        if n < 2:
            return speed_rms, 0.0
        dv = velocity[1:] - velocity[:-1]
        accel = np.sqrt(np.add.reduce(dv * dv, axis=1)) / s.resample_s
        capped = np.minimum(accel, _ACCEL_CAP * s.shake_accel_m_per_s2)
        return speed_rms, math.sqrt(float(np.add.reduce(capped**2)) / len(capped))

    @property
    def weights(self) -> dict[str, float]:
        """Current blend weights by expression name (each in [0, 1], summing to 1)."""
        return {name: float(w) for name, w in zip(EXPRESSIONS, self._weights, strict=True)}

    @property
    def dominant(self) -> str:
        """The expression with the largest weight."""
        return EXPRESSIONS[int(np.argmax(self._weights))]

    @property
    def features(self) -> dict[str, float]:
        """What the last update measured: elevation_deg, speed_rms_m_per_s, accel_rms_m_per_s2 (capped RMS)."""
        return dict(self._features)
