"""The oculomotor plant's behaviour: saccades on the human main sequence, smooth pursuit, the VOR (numpy only).

One cyclopean eye, its direction in the head frame as (yaw, pitch) (`neckhead.biomech.frames` convention: yaw about
the skull's z, positive left; pitch up). Each physics step `Oculomotor.step` gets what the brain gets: the target's
direction in the head frame (vision: the retina sees the target relative to the eye) and the head's angular
velocity from the skull's gyro (the semicircular canals), never the head's true orientation. It sums three systems:

* **Saccades.** A retinal error above `saccade_threshold_deg` programs a saccade that launches
  `saccade_latency_s` later (human latency ≈ 180–200 ms, Saslow 1967), or `saccade_corrective_latency_s` later
  when the error is there as the previous saccade lands (corrective saccades follow sooner, ≈ 100–150 ms,
  Becker 1989); its vector is fixed `saccade_dead_time_s`
  before launch (the "dead time", Becker & Jürgens 1979) from the error seen then, updated for the eye's and the
  head's own movement since (efference copy and gyro) and for the target's estimated motion since and, beyond
  what pursuit keeps doing, until the saccade ends (catch-up saccades account for the target's velocity, de
  Brouwer et al. 2002). Once launched a saccade is
  never retargeted; if the updated error is below the threshold at launch it is cancelled. Its duration is the
  main sequence of Carpenter (1988, *Movements of the Eyes*, 2nd ed.): D = 2.2 ms/deg · A + 21 ms; its peak
  velocity follows the saturating exponential form of the main sequence (Bahill, Clark & Stark 1975; Baloh et
  al. 1975), Vp = 500°/s · (1 − exp(−A / 7°)). The 7° is our choice, not a paper's: it makes Vp consistent with
  Carpenter's durations for a single-peaked pulse (peak/mean velocity 1.36 at 40°, 1.63 at 5°). The velocity
  pulse v(s) ∝ 1 − |2s − 1|^p over s = t/D (continuous, symmetric, finite acceleration) takes the exponent p =
  1/(k − 1) that gives that peak/mean ratio k, so both duration and peak velocity are reproduced; the discrete
  pulse is normalised to land exactly on the planned amplitude. Real saccades are skewed (longer deceleration)
  above ~20°; this pulse is not.
* **Smooth pursuit.** The target's own angular velocity is reconstructed as retinal slip plus the eye's and the
  head's velocity (Robinson's positive-feedback reconstruction, Robinson, Gordon & Gordon 1986), delayed by
  `pursuit_latency_s` (≈ 100 ms, Lisberger & Westbrook 1985), low-passed (`pursuit_time_constant_s`) and drives the
  gaze at `pursuit_gain` (≈ 0.9) up to `pursuit_linear_deg_s` (≈ 30°/s, Meyer, Lasker & Robinson 1985), the eye's
  pursuit speed saturating softly toward `pursuit_max_deg_s` beyond: the position error then grows and the
  saccade system fires catch-up saccades. On a sinusoid of frequency f in the linear range the gaze velocity has
  gain g / sqrt(1 + (2πfτ)²) and lags by latency + atan(2πfτ) / (2πf).
* **Vestibulo-ocular reflex.** The eye counter-rotates against the gyro's head angular velocity, delayed by
  `vor_latency_s` (≈ 7–10 ms, Aw et al. 1996) at `vor_gain` (≈ 1): the world-fixed line of sight moves in the
  head frame as ḋ = −ω × d, and the eye follows it. It stays on during saccades (linear summation), so a gaze
  shift lands where it was aimed whatever the head does meanwhile.

The eye's position is clamped to its range. Vergence is not modelled here: the caller adds each eye's geometric
offset (`neckhead.simulation.gaze.Eyes`). Torsion is not modelled.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class OculomotorSettings:
    """The eye's behaviour; defaults are the human figures cited in the module docstring."""

    saccade_latency_s: float = 0.2
    saccade_corrective_latency_s: float = 0.12
    """Latency of a saccade whose error is there as the previous one lands (a corrective saccade)."""
    saccade_dead_time_s: float = 0.08
    saccade_threshold_deg: float = 1.0
    saccade_ms_per_deg: float = 2.2
    saccade_intercept_ms: float = 21.0
    saccade_peak_deg_s: float = 500.0
    saccade_peak_scale_deg: float = 7.0
    pursuit_latency_s: float = 0.1
    pursuit_gain: float = 0.9
    pursuit_linear_deg_s: float = 30.0
    pursuit_max_deg_s: float = 35.0
    pursuit_time_constant_s: float = 0.02
    pursuit_input_limit_deg_s: float = 100.0
    """Faster target motion (a jump of the target) is not motion to pursuit: steps drive saccades only."""
    vor_gain: float = 1.0
    vor_latency_s: float = 0.008

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value)) or value < 0:
                raise ValueError(f"oculomotor setting {name} must be a finite number >= 0, got {value!r}")
        if self.saccade_dead_time_s > min(self.saccade_latency_s, self.saccade_corrective_latency_s):
            raise ValueError("saccade_dead_time_s must not exceed saccade_latency_s or saccade_corrective_latency_s")
        if self.pursuit_gain * self.pursuit_linear_deg_s >= self.pursuit_max_deg_s:
            raise ValueError("pursuit_max_deg_s must exceed pursuit_gain * pursuit_linear_deg_s")
        if self.saccade_peak_deg_s <= 0 or self.saccade_peak_scale_deg <= 0:
            raise ValueError("saccade_peak_deg_s and saccade_peak_scale_deg must be > 0")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def main_sequence_duration_s(amplitude_deg: float | np.ndarray, s: OculomotorSettings) -> float | np.ndarray:
    """Carpenter's (1988) saccade duration: 2.2 ms per degree + 21 ms."""
    return (s.saccade_ms_per_deg * np.asarray(amplitude_deg) + s.saccade_intercept_ms) / 1000.0


def main_sequence_peak_deg_s(amplitude_deg: float | np.ndarray, s: OculomotorSettings) -> float | np.ndarray:
    """Peak velocity saturating near 500°/s: Vp = Vmax (1 − exp(−A / C))."""
    return s.saccade_peak_deg_s * (1.0 - np.exp(-np.asarray(amplitude_deg) / s.saccade_peak_scale_deg))


def saccade_velocity_profile(amplitude_rad: float, dt_s: float, s: OculomotorSettings) -> np.ndarray:
    """Per-step speeds (rad/s) of a saccade of this amplitude: the main sequence's duration and peak velocity, a
    pulse 1 − |2s − 1|^p, normalised so the steps sum exactly to the amplitude."""
    amp_deg = math.degrees(abs(amplitude_rad))
    duration = float(main_sequence_duration_s(amp_deg, s))
    n = max(1, round(duration / dt_s))
    ratio = float(main_sequence_peak_deg_s(amp_deg, s)) * duration / max(amp_deg, 1e-9)
    ratio = min(max(ratio, 1.05), 3.0)  # a pulse's peak exceeds its mean; 1/(k-1) stays finite
    p = 1.0 / (ratio - 1.0)
    phase = (np.arange(n) + 0.5) / n
    w = 1.0 - np.abs(2.0 * phase - 1.0) ** p
    out: np.ndarray = abs(amplitude_rad) * w / (w.sum() * dt_s)
    return out


def pursuit_speed_deg_s(target_speed_deg_s: float, s: OculomotorSettings) -> float:
    """The eye's pursuit speed for a target speed: gain g up to the linear range, then a soft ceiling."""
    drive = s.pursuit_gain * target_speed_deg_s
    knee = s.pursuit_gain * s.pursuit_linear_deg_s
    if drive <= knee:
        return drive
    span = s.pursuit_max_deg_s - knee
    return knee + span * math.tanh((drive - knee) / span)


def line_of_sight_rate(yaw: float, pitch: float, omega: np.ndarray | Sequence[float]) -> tuple[float, float]:
    """(yaw, pitch) rates of a world-fixed direction seen in a frame turning at omega (rad/s, that frame's axes):
    ḋ = −ω × d. The eye moving at this rate keeps its line of sight still in the world."""
    return _line_of_sight_rate(_sight(yaw, pitch), (float(omega[0]), float(omega[1]), float(omega[2])))


_Sight = tuple[float, float, float, float, float]


def _sight(yaw: float, pitch: float) -> _Sight:
    """What `line_of_sight_rate` needs of the direction: cos(pitch), the unit vector, its horizontal part²."""
    cp = math.cos(pitch)
    dx, dy, dz = cp * math.cos(yaw), cp * math.sin(yaw), math.sin(pitch)
    return cp, dx, dy, dz, dx * dx + dy * dy


def _line_of_sight_rate(sight: _Sight, omega: tuple[float, float, float]) -> tuple[float, float]:
    cp, dx, dy, dz, horiz = sight
    wx, wy, wz = omega
    ddx, ddy, ddz = -(wy * dz - wz * dy), -(wz * dx - wx * dz), -(wx * dy - wy * dx)
    yaw_rate = (dx * ddy - dy * ddx) / horiz if horiz > 1e-12 else 0.0
    pitch_rate = ddz / cp if abs(cp) > 1e-6 else 0.0
    return yaw_rate, pitch_rate


@dataclass(frozen=True)
class Saccade:
    """One saccade as launched: when, from where, its vector, duration and peak speed."""

    t_launch_s: float
    start_rad: tuple[float, float]
    vector_rad: tuple[float, float]
    duration_s: float
    peak_deg_s: float

    @property
    def amplitude_deg(self) -> float:
        return math.degrees(math.hypot(*self.vector_rad))


class _Delay:
    """A fixed delay line of n steps (n = 0: no delay)."""

    def __init__(self, n: int, value: object) -> None:
        self.n = n
        self.buf: deque[object] = deque([value] * (n + 1), maxlen=n + 1)

    def push(self, value: object) -> object:
        self.buf.append(value)
        return self.buf[0]


@dataclass
class _Flight:
    speeds: np.ndarray
    unit: tuple[float, float]
    k: int = 0


@dataclass
class Oculomotor:
    """The cyclopean eye's state and its three systems; `step` once per physics step of `dt_s`."""

    settings: OculomotorSettings
    dt_s: float
    yaw_range_rad: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    pitch_range_rad: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    t_s: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    saccades: list[Saccade] = field(default_factory=list)
    """Every saccade launched since the last reset."""

    def __post_init__(self) -> None:
        self.reset(0.0, 0.0)

    def _steps(self, seconds: float) -> int:
        return max(0, round(seconds / self.dt_s))

    def reset(self, yaw: float, pitch: float, target: tuple[float, float] | None = None) -> None:
        """Eye at (yaw, pitch), at rest, the target (default: straight along the eye) still for all of the past."""
        s = self.settings
        self.t_s = 0.0
        self.yaw, self.pitch = self._clamp(yaw, pitch)
        target = target or (self.yaw, self.pitch)
        err = (target[0] - self.yaw, target[1] - self.pitch)
        self._prev_err = err
        self._last_self = (0.0, 0.0)
        self._self_motion = (0.0, 0.0)  # running sum of the retinal error change caused by the eye and head
        self._dead = _Delay(self._steps(s.saccade_dead_time_s), (err, self._self_motion))
        self._pursuit_in = _Delay(self._steps(s.pursuit_latency_s), (0.0, 0.0))
        self._vor_in = _Delay(self._steps(s.vor_latency_s), (0.0, 0.0, 0.0))
        self._target_vel = (0.0, 0.0)
        self._pending_launch_s: float | None = None
        self._landed_s = -math.inf
        self._flight: _Flight | None = None
        self.saccades = []
        self.pursuit_rad_s = (0.0, 0.0)
        # per-step constants of the settings (the same floats `step` computed from them every step before)
        self._input_limit_rad_s = math.radians(s.pursuit_input_limit_deg_s)
        self._alpha = self.dt_s / (s.pursuit_time_constant_s + self.dt_s)
        self._threshold_rad = math.radians(s.saccade_threshold_deg)

    def _clamp(self, yaw: float, pitch: float) -> tuple[float, float]:
        (ylo, yhi), (plo, phi) = self.yaw_range_rad, self.pitch_range_rad
        return min(max(yaw, ylo), yhi), min(max(pitch, plo), phi)

    @property
    def in_flight(self) -> bool:
        return self._flight is not None

    @property
    def gaze_shift(self) -> bool:
        """A saccade is programmed (within its latency) or in flight."""
        return self._flight is not None or self._pending_launch_s is not None

    def step(self, target_rad: tuple[float, float], gyro_rad_s: np.ndarray | tuple[float, float, float]) -> None:
        """Advance one step: `target_rad` is the target's (yaw, pitch) in the head frame now, `gyro_rad_s` the
        head's angular velocity in the head frame as the gyro reads it.

        Runs every physics step, so it works on plain floats and computes the direction's trigonometry once for
        the VOR and the self-motion bookkeeping (both at the eye's position before this step's move)."""
        s, dt = self.settings, self.dt_s
        err = (target_rad[0] - self.yaw, target_rad[1] - self.pitch)
        # self-motion's share of the error change during the last step is already in _self_motion: the rest is the
        # target's own motion (Robinson's reconstruction: slip + eye + head velocity)
        prev, last = self._prev_err, self._last_self
        tv_raw = ((err[0] - prev[0] - last[0]) / dt, (err[1] - prev[1] - last[1]) / dt)
        self._prev_err = err
        if math.hypot(*tv_raw) > self._input_limit_rad_s:  # a jump, not motion: it drives a saccade, not pursuit
            tv_raw = (0.0, 0.0)
        delayed_tv = self._pursuit_in.push(tv_raw)
        assert isinstance(delayed_tv, tuple)
        alpha = self._alpha
        tvx = self._target_vel[0] + alpha * (delayed_tv[0] - self._target_vel[0])
        tvy = self._target_vel[1] + alpha * (delayed_tv[1] - self._target_vel[1])
        self._target_vel = (tvx, tvy)
        tspeed = math.hypot(tvx, tvy)
        if tspeed > 0.0:
            scale = math.radians(pursuit_speed_deg_s(math.degrees(tspeed), s)) / tspeed
            self.pursuit_rad_s = (tvx * scale, tvy * scale)
        else:
            self.pursuit_rad_s = (0.0, 0.0)
        delayed = self._dead.push((err, self._self_motion))
        if self._flight is None:
            self._saccade_logic(err, delayed)
        gyro = (float(gyro_rad_s[0]), float(gyro_rad_s[1]), float(gyro_rad_s[2]))
        omega_late = self._vor_in.push(gyro)
        assert isinstance(omega_late, tuple)
        sight = _sight(self.yaw, self.pitch)
        vor = _line_of_sight_rate(sight, omega_late)
        vyaw = self.pursuit_rad_s[0] + s.vor_gain * vor[0]
        vpitch = self.pursuit_rad_s[1] + s.vor_gain * vor[1]
        if self._flight is not None:
            f = self._flight
            v = float(f.speeds[f.k])
            vyaw += v * f.unit[0]
            vpitch += v * f.unit[1]
            f.k += 1
            if f.k >= len(f.speeds):
                self._flight = None
                self._landed_s = self.t_s + dt
        old_yaw, old_pitch = self.yaw, self.pitch
        self.yaw, self.pitch = self._clamp(old_yaw + vyaw * dt, old_pitch + vpitch * dt)
        # what the next step's error change owes to the eye's move and the head's turn (as the gyro says)
        head = _line_of_sight_rate(sight, gyro)
        self._last_self = (head[0] * dt - (self.yaw - old_yaw), head[1] * dt - (self.pitch - old_pitch))
        self._self_motion = (self._self_motion[0] + self._last_self[0], self._self_motion[1] + self._last_self[1])
        self.t_s += dt

    def _saccade_logic(self, err: tuple[float, float], delayed: object) -> None:
        s = self.settings
        threshold = self._threshold_rad
        if self._flight is not None:
            return
        if self._pending_launch_s is None:
            if math.hypot(*err) > threshold:
                corrective = self.t_s - self._landed_s < 0.5 * self.dt_s
                latency = s.saccade_corrective_latency_s if corrective else s.saccade_latency_s
                self._pending_launch_s = self.t_s + latency
            return
        if self.t_s + 0.5 * self.dt_s < self._pending_launch_s:
            return
        self._pending_launch_s = None
        assert isinstance(delayed, tuple)
        (e_old, sm_old) = delayed
        # the error seen a dead time ago, updated by the self-motion since, and led by the target's motion
        ex = e_old[0] + self._self_motion[0] - sm_old[0] + self._target_vel[0] * s.saccade_dead_time_s
        ey = e_old[1] + self._self_motion[1] - sm_old[1] + self._target_vel[1] * s.saccade_dead_time_s
        duration = float(main_sequence_duration_s(math.degrees(math.hypot(ex, ey)), s))
        # during the flight pursuit keeps moving the eye too: lead by what the target gains on it
        ex += (self._target_vel[0] - self.pursuit_rad_s[0]) * duration
        ey += (self._target_vel[1] - self.pursuit_rad_s[1]) * duration
        goal = self._clamp(self.yaw + ex, self.pitch + ey)
        vec = (goal[0] - self.yaw, goal[1] - self.pitch)
        amp = math.hypot(*vec)
        if amp <= threshold:
            return
        speeds = saccade_velocity_profile(amp, self.dt_s, s)
        self._flight = _Flight(speeds, (vec[0] / amp, vec[1] / amp))
        self.saccades.append(
            Saccade(self.t_s, (self.yaw, self.pitch), vec, len(speeds) * self.dt_s, math.degrees(float(speeds.max())))
        )
