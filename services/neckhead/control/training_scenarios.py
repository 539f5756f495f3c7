"""Randomized training scenarios for closed-loop aggregation (DAgger rollouts), never the evaluation library.

Each is deterministic for its seed and always valid under the scenario rules of `neckhead.simulation.scenario`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neckhead.biomech.frames import base_to_world, directions
from neckhead.simulation.scenario import (
    EYE_MIDPOINT_NEUTRAL_M,
    LIBRARY_RANGE_DEG,
    MAX_DURATION_S,
    MAX_SHOULDER_DEG,
    Scenario,
    find_gaze_steps,
    interp_columns,
    relative_angles,
    sample_times,
)


def _sinusoids(
    rng: np.random.Generator, t: np.ndarray, amplitude: float, n: int, f_lo: float, f_hi: float
) -> np.ndarray:
    """A sum of n random-phase sinusoids whose amplitudes sum to `amplitude` (so |value| <= amplitude)."""
    weights = rng.uniform(0.3, 1.0, n)
    weights *= amplitude / weights.sum()
    freqs = rng.uniform(f_lo, f_hi, n)
    phases = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.asarray(
        np.sum(weights[:, None] * np.sin(2.0 * math.pi * freqs[:, None] * t[None, :] + phases[:, None]), axis=0)
    )


def _key_grid(duration_s: float, step_s: float) -> np.ndarray:
    """0, step, 2 step, ... and duration_s itself, no two closer than step/2."""
    n = max(1, math.ceil(duration_s / step_s - 0.5))
    return np.append(np.arange(n) * step_s, duration_s)


def random_scenario(
    seed: int,
    duration_s: float = 10.0,
    *,
    max_tilt_deg: float = 25.0,
    tone: bool = False,
    wagon: bool = False,
    edge_tilts: bool = False,
) -> Scenario:
    """A randomized training scenario for DAgger rollouts, deterministic for a seed and always valid.

    Shoulders: level (20 %), a fixed random tilt (40 %) or both axes varying smoothly (40 %), within
    ±max_tilt_deg. Doll: a sum of three random-phase sinusoids per axis in direction space relative to the
    base (seen from the eyes carried by the base), 0.7–1.2 m from the eyes, and in half of the scenarios gaze
    steps (keys 1 ms apart) of 25–40° every 1.5–4 s. Amplitudes are shrunk until the path keeps
    LIBRARY_RANGE_DEG seen both from the neutral and from the carried eye midpoint. With `tone` (a network with a
    tone input), a muscle-tone path too (`random_tone_keys`). With `wagon`, the base translates too
    (`random_wagon_keys`: bumps, starts and braking, lateral sway) and the doll is carried with it. With
    `edge_tilts`, half of the fixed tilts lie on the range's edge (`_edge_tilt`: one axis at ±max_tilt_deg), where a
    uniform draw seldom goes (4 % of the rollout time at |pitch| ≥ 30° of ±35°) though a 35° forward tilt needs
    twice the effort of any other (docs/closed-loop.md, "The 35° forward tilt"). Without any of them, the scenario
    is exactly as before; each draws from its own generator, so the doll path stays that of the plain scenario.
    """
    _check_arguments(seed, duration_s, max_tilt_deg)
    rng = np.random.default_rng(seed)
    mode = rng.choice(["level", "fixed_tilt", "varying_shoulders"], p=[0.2, 0.4, 0.4])
    shoulder_keys = _shoulder_keys(rng, mode, duration_s, max_tilt_deg)
    edge = edge_tilts and mode == "fixed_tilt" and _edge_tilt(seed, max_tilt_deg)
    if edge:
        shoulder_keys = np.array([[0.0, *edge]])
    steps = _step_times(rng, duration_s)
    path = _doll_path(rng, _doll_times(duration_s, steps), steps)
    shoulders_at = np.radians(interp_columns(path.times, shoulder_keys))
    eye_carried = base_to_world(
        np.broadcast_to(EYE_MIDPOINT_NEUTRAL_M, (len(path.times), 3)), shoulders_at[:, 0], shoulders_at[:, 1]
    )
    base_keys = random_wagon_keys(seed, float(duration_s)) if wagon else None
    if base_keys is not None:
        eye_carried = eye_carried + interp_columns(path.times, base_keys)  # the doll rides on the wagon
    for attempt in range(40):
        target = eye_carried + base_to_world(path.relative_target(attempt), shoulders_at[:, 0], shoulders_at[:, 1])
        keys = np.round(np.column_stack([path.times, target]), 5)
        t = sample_times(float(duration_s), keys, shoulder_keys, base_keys=base_keys)
        worst = max(
            float(np.max(np.abs(relative_angles(keys, shoulder_keys, t, eyes, base_keys=base_keys))))
            for eyes in ("neutral", "carried")
        )
        if worst <= LIBRARY_RANGE_DEG:
            found = find_gaze_steps(keys, EYE_MIDPOINT_NEUTRAL_M, 20.0)
            description = (
                f"random training scenario, seed {seed}: {mode.replace('_', ' ')} shoulders, a smooth "
                "doll path" + (f", gaze steps at {', '.join(f'{v:g}' for v in found)} s" if found else "")
            )
            tags: tuple[str, ...] = (str(mode), "gaze_steps") if found else (str(mode),)
            if edge:
                description += f", the tilt on the range's edge ({edge[0]:g}°, {edge[1]:g}°)"
            if base_keys is not None:
                description += ", on a moving wagon (bumps, starts and braking, sway; the doll carried with it)"
                tags += ("wagon",)
            return Scenario(
                name=f"random-{seed}",
                duration_s=float(duration_s),
                target_keys=keys,
                shoulder_keys=shoulder_keys,
                description=description,
                tags=tags,
                tone_keys=random_tone_keys(seed, float(duration_s)) if tone else None,
                base_keys=base_keys,
            )
    raise AssertionError(f"random_scenario({seed}) found no path within ±{LIBRARY_RANGE_DEG}°")  # pragma: no cover


def _edge_tilt(seed: int, max_tilt_deg: float) -> tuple[float, float] | None:
    """For half of the seeds, a (pitch, roll) tilt with one axis (either, either sign) at ±max_tilt_deg and the other
    uniform within it; else None. Its own generator (seeded from `seed`)."""
    rng = np.random.default_rng([seed, 35])
    if rng.uniform() >= 0.5:
        return None
    tilt = rng.uniform(-max_tilt_deg, max_tilt_deg, 2)
    tilt[int(rng.integers(2))] = max_tilt_deg * (1.0 if rng.uniform() < 0.5 else -1.0)
    return float(round(tilt[0], 4)), float(round(tilt[1], 4))


def random_tone_keys(seed: int, duration_s: float) -> np.ndarray:
    """(k, 2) muscle-tone keys: a uniform random tone in [0, 1] held for 1-3 s, then a 0.3 s ramp to the next.
    Its own generator (seeded from `seed`), so the shoulder and doll paths stay those of the scenario without tone."""
    rng = np.random.default_rng([seed, 16])
    keys, t, tone = [[0.0, float(rng.uniform())]], 0.0, 0.0
    while True:
        tone = keys[-1][1]
        t += float(rng.uniform(1.0, 3.0))
        if t + 0.3 >= duration_s:
            break
        keys += [[t, tone], [t + 0.3, float(rng.uniform())]]
        t += 0.3
    return np.round(np.array(keys), 5)


WAGON_DT_S = 0.01
"""Key step of the random wagon paths, as the library's: linear keys every 10 ms, so each 10 ms control tick feels
the path's mean acceleration over it (a linear path accelerates only at its keys)."""

WAGON_BUMP_HZ = (1.0, 4.0)
WAGON_BUMP_PEAK_M_S2 = (2.0, 3.0)
WAGON_LONGITUDINAL_M_S2 = (2.5, 3.5)
WAGON_SPEED_M_S = (0.8, 1.6)
WAGON_SWAY_HZ = (0.5, 1.2)
WAGON_SWAY_PEAK_M_S2 = (1.5, 2.5)
_JERK_RAMP_S = 0.1


def random_wagon_keys(seed: int, duration_s: float) -> np.ndarray:
    """(k, 4) base translation keys [t_s, x_m, y_m, z_m] every WAGON_DT_S: a random sequence of wagon events like
    the library's wagon_bumps, wagon_braking and wagon_sway, 0.3–1.5 s apart from 0.3–1.5 s on (none starts in the
    last second): vertical bumps (one frequency in 1–4 Hz, peak 2–3 m/s², 1.5–4 s, raised-cosine onsets),
    starts to 0.8–1.6 m/s and braking to a stop (2.5–3.5 m/s², jerk-limited over 0.1 s; a start is always
    followed by a braking before the next start), and lateral sway (two frequencies in 0.5–1.2 Hz, peak
    1.5–2.5 m/s², 2–5 s). The wagon travels forward from the origin (backward once it is over 15 m out, braking
    again before 5 m), so it stays within a few tens of metres. Its own generator (seeded from `seed`)."""
    rng = np.random.default_rng([seed, 15])
    n = math.floor(duration_s / WAGON_DT_S + 1e-9) + 1
    t = np.arange(n) * WAGON_DT_S
    acc_x = np.zeros(n)
    y, z = np.zeros(n), np.zeros(n)
    v, x_est, t_event = 0.0, 0.0, float(rng.uniform(0.3, 1.5))
    while t_event < duration_s - 1.0:
        room = duration_s - t_event
        must_brake = v != 0.0 and (x_est < 5.0 if v < 0.0 else x_est > 30.0)
        kind = "longitudinal" if must_brake else str(rng.choice(["bumps", "longitudinal", "sway"]))
        if kind == "bumps":
            length = min(float(rng.uniform(1.5, 4.0)), room)
            z += _windowed(t, t_event, length, [float(rng.uniform(*WAGON_BUMP_HZ))], rng, WAGON_BUMP_PEAK_M_S2)
        elif kind == "sway":
            length = min(float(rng.uniform(2.0, 5.0)), room)
            freqs = list(rng.uniform(*WAGON_SWAY_HZ, 2))
            y += _windowed(t, t_event, length, freqs, rng, WAGON_SWAY_PEAK_M_S2)
        else:
            a = float(rng.uniform(*WAGON_LONGITUDINAL_M_S2))
            start = float(rng.uniform(*WAGON_SPEED_M_S)) * (-1.0 if x_est > 15.0 else 1.0)
            dv = start if v == 0.0 else -v  # a start from rest, else braking to a stop
            length = abs(dv) / a + _JERK_RAMP_S
            acc_x += math.copysign(a, dv) * _trapezoid(t, t_event, t_event + length)
            x_est += v * length + 0.5 * dv * length
            v += dv
        gap = float(rng.uniform(0.3, 1.5))
        x_est += v * (length + gap)
        t_event += length + gap
    x = _integrate(acc_x)
    keys = np.column_stack([t, x, y, z])
    if t[-1] < duration_s - 1e-9:  # the last key at duration_s itself, continuing the last interval's motion
        tail = keys[-1] + (keys[-1] - keys[-2]) * (duration_s - t[-1]) / WAGON_DT_S
        keys = np.vstack([keys, np.append(duration_s, tail[1:])])
    return np.round(keys, 6)


def _trapezoid(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """1 on [t0 + ramp, t1 - ramp], linear ramps over _JERK_RAMP_S to 0 at t0 and t1 (its integral: t1 - t0 - ramp)."""
    out: np.ndarray = np.clip((t - t0) / _JERK_RAMP_S, 0.0, 1.0) * np.clip((t1 - t) / _JERK_RAMP_S, 0.0, 1.0)
    return out


def _integrate(acc: np.ndarray) -> np.ndarray:
    """Position from rest at 0 under the acceleration sampled every WAGON_DT_S (constant over each interval)."""
    dt = WAGON_DT_S
    v = np.concatenate([[0.0], np.cumsum(acc[:-1]) * dt])
    out: np.ndarray = np.concatenate([[0.0], np.cumsum(v[:-1] + 0.5 * acc[:-1] * dt) * dt])
    return out


def _windowed(
    t: np.ndarray,
    t0: float,
    length: float,
    freqs: list[float],
    rng: np.random.Generator,
    peak_range: tuple[float, float],
) -> np.ndarray:
    """A displacement: random-phase sinusoids at `freqs` under raised-cosine onsets (0.4 s, or a quarter of the
    length), scaled so that its peak acceleration on the key grid is uniform in peak_range; zero outside."""
    ramp = min(0.4, 0.25 * length)
    up = np.clip((t - t0) / ramp, 0.0, 1.0)
    down = np.clip((t0 + length - t) / ramp, 0.0, 1.0)
    env = 0.5 - 0.5 * np.cos(np.pi * np.minimum(up, down))
    weights = rng.uniform(0.4, 1.0, len(freqs))
    phases = rng.uniform(0.0, 2.0 * math.pi, len(freqs))
    wave = np.sum(
        [w * np.sin(2.0 * math.pi * f * (t - t0) + p) / f**2 for w, f, p in zip(weights, freqs, phases, strict=True)],
        axis=0,
    )
    part = env * wave
    acc = np.zeros_like(part)
    acc[1:-1] = (part[2:] - 2.0 * part[1:-1] + part[:-2]) / WAGON_DT_S**2
    peak = float(np.max(np.abs(acc)))
    out: np.ndarray = part * float(rng.uniform(*peak_range)) / peak if peak > 0.0 else part
    return out


def _check_arguments(seed: int, duration_s: float, max_tilt_deg: float) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if not (math.isfinite(duration_s) and 1.0 <= duration_s <= MAX_DURATION_S):
        raise ValueError(f"duration_s must be in [1, {MAX_DURATION_S:g}] s, got {duration_s}")
    if not (math.isfinite(max_tilt_deg) and 0.0 <= max_tilt_deg <= MAX_SHOULDER_DEG):
        raise ValueError(f"max_tilt_deg must be in [0, {MAX_SHOULDER_DEG:g}], got {max_tilt_deg}")


def _shoulder_keys(rng: np.random.Generator, mode: str, duration_s: float, max_tilt_deg: float) -> np.ndarray:
    """(t, pitch_deg, roll_deg) keys: level, one fixed random tilt, or both axes varying smoothly."""
    if mode == "level":
        shoulder_keys = np.array([[0.0, 0.0, 0.0]])
    elif mode == "fixed_tilt":
        shoulder_keys = np.array([[0.0, *rng.uniform(-max_tilt_deg, max_tilt_deg, 2)]])
    else:
        ts = _key_grid(duration_s, 0.1)
        axes = []
        for _ in range(2):
            tilt_center = rng.uniform(-0.4, 0.4) * max_tilt_deg
            axes.append(tilt_center + _sinusoids(rng, ts, max_tilt_deg - abs(tilt_center), 2, 0.05, 0.25))
        shoulder_keys = np.column_stack([ts, *axes])
    shoulder_keys[:, 1:] = np.clip(np.round(shoulder_keys[:, 1:], 4), -max_tilt_deg, max_tilt_deg)
    return shoulder_keys


def _step_times(rng: np.random.Generator, duration_s: float) -> list[float]:
    """In half of the scenarios, gaze-step times every 1.5–4 s (the first at 1–3 s, none in the last second)."""
    steps: list[float] = []
    if rng.uniform() < 0.5:
        t_next = rng.uniform(1.0, 3.0)
        while t_next < duration_s - 1.0:
            steps.append(round(float(t_next), 3))
            t_next += rng.uniform(1.5, 4.0)
    return steps


def _doll_times(duration_s: float, steps: list[float]) -> np.ndarray:
    """Key times: a 50 ms grid cleared around each step, plus each step's two keys 1 ms apart."""
    grid = _key_grid(duration_s, 0.05)
    for ts_ in steps:
        grid = grid[np.abs(grid - ts_ - 0.0005) > 0.011]
    return np.unique(np.concatenate([grid, steps, np.array(steps) + 0.001])) if steps else grid


@dataclass(frozen=True)
class _DollPath:
    """The doll's path relative to the base, in direction space: a centre, step offsets and a smooth part."""

    times: np.ndarray
    center: np.ndarray
    budget: np.ndarray
    smooth_share: float
    offsets: np.ndarray
    yaw_s: np.ndarray
    pitch_s: np.ndarray
    distance: np.ndarray

    def relative_target(self, attempt: int) -> np.ndarray:
        """(n, 3) doll positions from the carried eyes in the base frame, shrunk more at each attempt."""
        smooth = self.smooth_share * 0.85**attempt  # shrink the smooth path first, the steps and the centre later
        steps_scale = 0.9 ** max(0, attempt - 8)
        yaw = steps_scale * (self.center[0] + self.offsets[:, 0]) + smooth * self.budget[0] * self.yaw_s
        pitch = steps_scale * (self.center[1] + self.offsets[:, 1]) + smooth * self.budget[1] * self.pitch_s
        rel: np.ndarray = directions(np.radians(yaw), np.radians(pitch)) * self.distance[:, None]
        return rel


def _doll_path(rng: np.random.Generator, times: np.ndarray, steps: list[float]) -> _DollPath:
    center = rng.uniform(-5.0, 5.0, 2) if steps else rng.uniform(-10.0, 10.0, 2)
    budget = LIBRARY_RANGE_DEG - 4.0 - np.abs(center)
    smooth_share = 0.35 if steps else 1.0
    yaw_s = _sinusoids(rng, times, 1.0, 3, 0.03, 0.3)
    pitch_s = _sinusoids(rng, times, 1.0, 3, 0.03, 0.3)
    distance = 0.95 + _sinusoids(rng, times, 0.25, 2, 0.02, 0.15)
    offsets = _step_offsets(rng, times, steps, (1.0 - smooth_share) * budget)
    return _DollPath(
        times=times,
        center=center,
        budget=budget,
        smooth_share=smooth_share,
        offsets=offsets,
        yaw_s=yaw_s,
        pitch_s=pitch_s,
        distance=distance,
    )


def _step_offsets(rng: np.random.Generator, times: np.ndarray, steps: list[float], box: np.ndarray) -> np.ndarray:
    """(n, 2) yaw/pitch offsets (deg): each step jumps 25–40° in a random heading, staying within ±box."""
    offsets = np.zeros((len(times), 2))
    offset = np.zeros(2)
    for ts_ in steps:
        for _ in range(100):
            heading = rng.uniform(0.0, 2.0 * math.pi)
            new = offset + rng.uniform(25.0, 40.0) * np.array([math.cos(heading), math.sin(heading)])
            if np.all(np.abs(new) <= box):
                break
        else:  # the box corner farthest from here: at least half the box's diagonal (> 25°) away
            new = -np.sign(offset + 1e-12) * box
        offset = new
        offsets[times > ts_ + 0.0005] = offset
    return offsets
