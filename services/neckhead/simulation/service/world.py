"""The live session's world: a scenario that loops, and the wagon (the shoulder base's translation) moved live.

Framework-free (numpy). The closed loop drives the base through joints with the path's second difference as the
feedforward acceleration (`biomech.base_drive`), so a jump in the commanded translation would be an impulse of
1/dt² (a 1 cm jump in 1 ms: 10,000 m/s²). A live `SetBase` therefore never jumps: the base goes from where it is
(its position, velocity and acceleration) to the new goal along a quintic blend whose peak acceleration stays
within `BASE_MAX_ACCEL_M_S2` (the library's braking, 3 m/s²) and which lasts at least `BASE_MIN_BLEND_S`. Releasing
it blends back onto the scenario's path the same way. A live `SetShoulders` is the same problem in the base's pitch
and roll hinges (a 10° jump in 1 ms would be a 3,000 rad/s² kick on the neck), so the shoulders blend too, within
`SHOULDERS_MAX_ACCEL_RAD_S2`.

Looping: times past the scenario's end start again. A base path that does not close on itself (wagon_braking
ends 9 m ahead) carries on from where the last lap ended: each lap is shifted by the path's end-to-start
displacement, the doll's scripted path with it (the library's wagon dolls ride on the wagon), so the base never
jumps back at the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from neckhead.simulation.loop import World
from neckhead.simulation.scenario import Scenario

BASE_LIMIT_M = 0.3
"""SetBase's range: each coordinate of the live base position within ±0.3 m of the origin (the wagon's play)."""
BASE_MAX_ACCEL_M_S2 = 3.0
"""Peak acceleration of a live base move (beyond what the base already had): the library's braking."""
BASE_MIN_BLEND_S = 0.4
"""The shortest live base move (a small step still takes this long)."""
SHOULDERS_MAX_ACCEL_RAD_S2 = 10.0
"""Peak angular acceleration of a live shoulder move (beyond what the shoulders already had): a 20° tilt takes
0.45 s, 35° 0.59 s, a smaller one `BASE_MIN_BLEND_S` (a person tilting the torso, not a jolt)."""
_FD_S = 0.01
"""The finite-difference step that reads the base's velocity and acceleration off its path (a control tick)."""


def quintic_coefficients(e0: np.ndarray, v0: np.ndarray, a0: np.ndarray, duration_s: float) -> np.ndarray:
    """(6, k) coefficients c of e(τ) = Σ c_i τ^i with e, e', e'' = e0, v0, a0 at τ = 0 and 0, 0, 0 at τ = T."""
    t = float(duration_s)
    e0, v0, a0 = (np.asarray(x, dtype=np.float64) for x in (e0, v0, a0))
    c3 = (-20.0 * e0 - 12.0 * v0 * t - 3.0 * a0 * t**2) / (2.0 * t**3)
    c4 = (30.0 * e0 + 16.0 * v0 * t + 3.0 * a0 * t**2) / (2.0 * t**4)
    c5 = (-12.0 * e0 - 6.0 * v0 * t - a0 * t**2) / (2.0 * t**5)
    return np.stack([e0, v0, 0.5 * a0, c3, c4, c5])


@dataclass(frozen=True)
class Blend:
    """An offset that decays from (e0, v0, a0) at `t0_s` to zero at `t0_s + duration_s`, smoothly (quintic)."""

    t0_s: float
    duration_s: float
    coeffs: np.ndarray
    """(6, k)."""

    @staticmethod
    def plan(
        t0_s: float,
        e0: np.ndarray,
        v0: np.ndarray,
        a0: np.ndarray,
        *,
        max_accel: float = BASE_MAX_ACCEL_M_S2,
        min_duration_s: float = BASE_MIN_BLEND_S,
    ) -> Blend:
        """The shortest blend (≥ min_duration_s) whose acceleration stays within max_accel (or |a0|, if larger:
        the blend starts with the acceleration the base already has)."""
        e0, v0, a0 = (np.asarray(x, dtype=np.float64) for x in (e0, v0, a0))
        limit = max(max_accel, float(np.max(np.abs(a0))) if a0.size else 0.0) * (1.0 + 1e-9)
        dist = float(np.max(np.abs(e0))) if e0.size else 0.0
        # a rest-to-rest quintic over T peaks at 10/√3 · d / T² (5.77 d / T²): start there, lengthen until it fits
        duration = max(min_duration_s, math.sqrt(5.7735 * dist / max_accel) if dist > 0 else 0.0)
        for _ in range(60):
            blend = Blend(float(t0_s), duration, quintic_coefficients(e0, v0, a0, duration))
            if blend.peak_accel() <= limit:
                return blend
            duration *= 1.15
        return blend

    def _tau(self, t_s: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(t_s, dtype=np.float64) - self.t0_s, 0.0, self.duration_s)

    def offset(self, t_s: np.ndarray) -> np.ndarray:
        """(n, k) the offset at the times t_s (n,): zero once the blend is over."""
        tau = self._tau(t_s)[:, None]
        c = self.coeffs
        out = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        return np.asarray(out)

    def accel(self, t_s: np.ndarray) -> np.ndarray:
        """(n, k) the offset's second derivative at the times t_s (inside the blend)."""
        tau = self._tau(t_s)[:, None]
        c = self.coeffs
        return np.asarray(2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5])))

    def peak_accel(self, samples: int = 201) -> float:
        return float(np.max(np.abs(self.accel(self.t0_s + np.linspace(0.0, self.duration_s, samples)))))

    def over(self, t_s: float) -> bool:
        return t_s >= self.t0_s + self.duration_s


class LiveWorld(World):
    """A scenario's world as a live session plays it: looped (optionally) and with the wagon moved live."""

    def __init__(self, scenario: Scenario, *, loop: bool = True) -> None:
        super().__init__(scenario)
        self.loop = loop
        self.base_blend: Blend | None = None
        self.shoulders_blend: Blend | None = None
        keys = scenario.base_keys
        self._lap_m = (
            np.asarray(scenario.base_path_m(np.array([scenario.duration_s]))[0] - scenario.base_path_m(np.zeros(1))[0])
            if loop and keys is not None and scenario.duration_s > 0
            else np.zeros(3)
        )
        self._laps = bool(np.any(self._lap_m != 0.0))

    def _wrap(self, t: Any) -> Any:
        """Times past the end start again; times before 0 (the base drive looks one step back at t = 0) stay,
        held at the first key: wrapping them to the end would jolt the base at the start of a moving-shoulder run."""
        d = self.scenario.duration_s
        if not self.loop or d <= 0:
            return t
        return np.where(np.asarray(t) > d, np.mod(t, d), t)

    def _lap_shift(self, t_s: np.ndarray) -> np.ndarray | None:
        """(n, 3) the displacement the laps so far added to the base's (and the scripted doll's) path; None when
        there is none (a closed path, or no looping)."""
        d = self.scenario.duration_s
        if not self._laps:
            return None
        t = np.asarray(t_s, dtype=np.float64)
        laps = np.where(t > d, np.floor(t / d), 0.0)
        return laps[:, None] * self._lap_m

    @property
    def base_live(self) -> bool:
        """Whether SetBase holds the base (not the scenario's path)."""
        return self.base_override_m is not None

    # --- the doll and the shoulders, looped ---
    def target_m(self, t_s: float) -> np.ndarray:
        return np.asarray(self.target_path_m(np.array([float(t_s)]))[0])

    def target_path_m(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        if self.target_override_m is not None:
            return np.broadcast_to(self.target_override_m, (len(t), 3))
        path = self.scenario.target_path_m(self._wrap(t))
        shift = self._lap_shift(t)
        return np.asarray(path if shift is None else path + shift)

    def shoulders_rad(self, t_s: float) -> tuple[float, float]:
        if self.shoulders_blend is None:
            return super().shoulders_rad(float(self._wrap(t_s)))
        pitch, roll = self.shoulders_path_rad(np.array([float(t_s)]))[0]
        return float(pitch), float(roll)

    def shoulders_path_rad(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 2) pitch, roll: the live tilt or the looped scenario's, plus the blend that carries them there."""
        t = np.asarray(t_s, dtype=np.float64)
        out = super().shoulders_path_rad(self._wrap(t))
        if self.shoulders_blend is not None:
            out = out + self.shoulders_blend.offset(t)
        return np.asarray(out)

    def move_shoulders(self, pitch_rad: float | None, roll_rad: float, t_s: float) -> Blend:
        """Tilt the shoulders to a live pitch and roll (None: back to the scenario's path) from sim time t_s on,
        along a blend from where they are now (angle, rate and angular acceleration)."""
        p, v, a = self._shoulder_kinematics(t_s)
        self.command_shoulders(pitch_rad, roll_rad)
        self.shoulders_blend = None
        q, w, b = self._shoulder_kinematics(t_s)
        self.shoulders_blend = Blend.plan(t_s, p - q, v - w, a - b, max_accel=SHOULDERS_MAX_ACCEL_RAD_S2)
        return self.shoulders_blend

    def _shoulder_kinematics(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = _FD_S
        p = self.shoulders_path_rad(np.array([t_s - h, t_s, t_s + h]))
        return p[1], (p[2] - p[0]) / (2 * h), (p[2] - 2 * p[1] + p[0]) / (h * h)

    # --- the wagon ---
    def base_path_m(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) the base's translation at the times t_s: the live goal or the looped scenario path, plus the
        blend that carries the base there smoothly."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.base_override_m is not None:
            out = np.broadcast_to(self.base_override_m, (len(t), 3))
        elif self.scenario.base_keys is None:
            out = np.zeros((len(t), 3))
        else:
            out = self.scenario.base_path_m(self._wrap(t))
            shift = self._lap_shift(t)
            if shift is not None:
                out = out + shift
        if self.base_blend is not None:
            out = out + self.base_blend.offset(t)
        return np.asarray(out)

    def base_poses(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        return np.column_stack([self.base_path_m(t), self.shoulders_path_rad(t)])

    def _kinematics(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = _FD_S
        p = self.base_path_m(np.array([t_s - h, t_s, t_s + h]))
        return p[1], (p[2] - p[0]) / (2 * h), (p[2] - 2 * p[1] + p[0]) / (h * h)

    def move_base(self, position_m: np.ndarray | None, t_s: float) -> Blend:
        """Hold the base at a live position (None: hand it back to the scenario's path) from sim time t_s on,
        reached along a blend from where the base is now. `World.command_base` sets the goal."""
        p, v, a = self._kinematics(t_s)
        self.command_base(position_m)
        self.base_blend = None
        q, w, b = self._kinematics(t_s)
        self.base_blend = Blend.plan(t_s, p - q, v - w, a - b)
        return self.base_blend

    def settle(self, t_s: float) -> None:
        """Forget the blends that are over (their offsets are zero from then on)."""
        if self.base_blend is not None and self.base_blend.over(t_s):
            self.base_blend = None
        if self.shoulders_blend is not None and self.shoulders_blend.over(t_s):
            self.shoulders_blend = None
