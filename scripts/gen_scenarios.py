"""Writes the scenario library (services/neckhead/simulation/scenarios/*.json) of neckhead; reproducible, no randomness.

Run from the repo root: .venv/bin/python scripts/gen_scenarios.py [--check] (--check: the shipped JSON matches)
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from neckhead.biomech.frames import angle_between, directions
from neckhead.simulation.scenario import (
    EYE_MIDPOINT_NEUTRAL_M,
    Scenario,
    dumps_scenario,
    loads_scenario,
)

OUT = Path("services/neckhead/simulation/scenarios")
EYE = EYE_MIDPOINT_NEUTRAL_M
TAU = 2 * math.pi


def grid(duration_s: float, step_s: float) -> np.ndarray:
    n = round(duration_s / step_s)
    return np.arange(n + 1) * step_s


def from_eyes(t: np.ndarray, yaw_deg: np.ndarray, pitch_deg: np.ndarray, dist_m: np.ndarray) -> np.ndarray:
    p = EYE + directions(np.radians(yaw_deg), np.radians(pitch_deg)) * np.asarray(dist_m, dtype=float).reshape(-1, 1)
    keys: np.ndarray = np.round(np.column_stack([t, p]), 5)
    return keys


def lissajous(
    duration_s: float,
    yaw_amp: float,
    pitch_amp: float,
    yaw_c: float = 0.0,
    pitch_c: float = 0.0,
    f_yaw: float = 0.1,
    f_pitch: float = 0.15,
    step: float = 0.05,
    dist: tuple[float, float, float] = (0.9, 0.1, 0.05),
) -> np.ndarray:
    t = grid(duration_s, step)
    yaw = yaw_c + yaw_amp * np.sin(TAU * f_yaw * t)
    pitch = pitch_c + pitch_amp * np.sin(TAU * f_pitch * t)
    r = dist[0] + dist[1] * np.sin(TAU * dist[2] * t)
    return from_eyes(t, yaw, pitch, r)


def fixed(pitch: float, roll: float) -> np.ndarray:
    return np.array([[0.0, pitch, roll]])


def make() -> list[Scenario]:
    out = []
    out.append(
        Scenario(
            name="level_doll_orbit",
            duration_s=20.0,
            target_keys=lissajous(20.0, 35.0, 20.0),
            shoulder_keys=fixed(0, 0),
            description="Level shoulders; the doll circles in front of the head 0.8-1.0 m from the eyes (Lissajous "
            "±35° yaw at 0.1 Hz, ±20° pitch at 0.15 Hz), as in the gaze demonstration of Lee & "
            "Terzopoulos 2006, Fig. 10.",
            tags=("level",),
        )
    )
    tilts = {
        "tilt_forward_25": (25.0, 0.0, "forward (pitch +25°)"),
        "tilt_back_25": (-25.0, 0.0, "back (pitch -25°)"),
        "tilt_left_25": (0.0, 25.0, "left shoulder up (roll +25°)"),
        "tilt_right_25": (0.0, -25.0, "right shoulder up (roll -25°)"),
    }
    amps = {
        "tilt_forward_25": (30.0, 10.0),
        "tilt_back_25": (30.0, 10.0),
        "tilt_left_25": (32.0, 14.0),
        "tilt_right_25": (32.0, 14.0),
    }
    for name, (pitch, roll, what) in tilts.items():
        ya, pa = amps[name]
        out.append(
            Scenario(
                name=name,
                duration_s=20.0,
                target_keys=lissajous(20.0, ya, pa),
                shoulder_keys=fixed(pitch, roll),
                description=f"Shoulders fixed {what}; the doll circles in front of the eyes at eye level "
                f"(Lissajous ±{ya:g}° yaw, ±{pa:g}° pitch in the world, 0.8-1.0 m), so the neck must hold "
                "the tilt's offset.",
                tags=("fixed_tilt",),
            )
        )
    ts = grid(30.0, 0.1)
    sh = np.round(np.column_stack([ts, 25.0 * np.sin(TAU * 0.13 * ts), 25.0 * np.sin(TAU * 0.21 * ts + 1.0)]), 4)
    out.append(
        Scenario(
            name="varying_shoulders",
            duration_s=30.0,
            target_keys=lissajous(30.0, 25.0, 8.0, f_yaw=0.1, f_pitch=0.17, dist=(0.95, 0.1, 0.04)),
            shoulder_keys=sh,
            description="Both shoulder axes sway continuously within ±25° (pitch at 0.13 Hz, roll at 0.21 Hz: "
            "incommensurate, the wagon) while the doll moves in front of the eyes (±25° yaw at 0.1 Hz, ±8° "
            "pitch at 0.17 Hz, 0.85-1.05 m).",
            tags=("varying_shoulders",),
        )
    )
    out += wide_shoulders()
    for name, sh_keys, pitch_c, what in (
        ("gaze_steps_40", fixed(0, 0), 0.0, "Level shoulders"),
        ("gaze_steps_40_tilted", fixed(15.0, -10.0), 0.0, "Shoulders fixed at pitch 15°, roll -10°"),
    ):
        out.append(
            Scenario(
                name=name,
                duration_s=12.0,
                target_keys=gaze_steps(pitch_c),
                shoulder_keys=sh_keys,
                description=f"{what}; the doll jumps by 40° (keys 1 ms apart) at 1.5, 3, 5.5, 7, 9 and "
                "10.5 s: yaw -20°<->+20°, pitch -20°<->+20°, diagonal, 1 m "
                "from the eyes; the glides between the pairs "
                "take 0.5 s and are not steps.",
                tags=("gaze_steps",),
            )
        )
    out += eye_scenarios()
    out.append(doll_face())
    out += wagon_scenarios()
    return out


def wide_shoulders() -> list[Scenario]:
    """Issue 15 §3: the tilts at ±35° (the `wide` grid's edge) and both axes sweeping ±35°. The doll's pitch swing
    is smaller than at ±25° so that, relative to a base tilted 35°, it stays within the library's ±42°."""
    out = []
    tilts = {
        "tilt_forward_35": (35.0, 0.0, "forward (pitch +35°)", (26.0, 4.0, -5.0)),
        "tilt_back_35": (-35.0, 0.0, "back (pitch -35°)", (30.0, 5.0, 0.0)),
        "tilt_left_35": (0.0, 35.0, "left shoulder up (roll +35°)", (30.0, 8.0, 0.0)),
        "tilt_right_35": (0.0, -35.0, "right shoulder up (roll -35°)", (30.0, 8.0, 0.0)),
    }
    for name, (pitch, roll, what, (ya, pa, pc)) in tilts.items():
        out.append(
            Scenario(
                name=name,
                duration_s=20.0,
                target_keys=lissajous(20.0, ya, pa, pitch_c=pc, f_yaw=0.15, f_pitch=0.25),
                shoulder_keys=fixed(pitch, roll),
                description=f"Shoulders fixed {what}, the wide grid's edge; the doll circles in front of the eyes "
                f"{'at eye level' if not pc else f'{-pc:g}° below eye level'} (Lissajous ±{ya:g}° yaw at 0.15 Hz, "
                f"±{pa:g}° pitch at 0.25 Hz in the world, 0.8-1.0 m: faster than at ±25°, so that the smaller swing "
                "still reads as moving, not held), within the library's ±42° of the tilted base.",
                tags=("fixed_tilt",),
            )
        )
    ts = grid(30.0, 0.1)
    sh = np.round(np.column_stack([ts, 35.0 * np.sin(TAU * 0.13 * ts), 35.0 * np.sin(TAU * 0.21 * ts + 1.0)]), 4)
    out.append(
        Scenario(
            name="varying_shoulders_35",
            duration_s=30.0,
            target_keys=lissajous(30.0, 12.0, 3.0, pitch_c=-4.0, f_yaw=0.25, f_pitch=0.4, dist=(0.95, 0.1, 0.04)),
            shoulder_keys=sh,
            description="Both shoulder axes sway continuously within ±35° (pitch at 0.13 Hz, roll at 0.21 Hz, as in "
            "varying_shoulders) while the doll moves in front of the eyes, 4° below eye level (±12° yaw at "
            "0.25 Hz, ±3° pitch at 0.4 Hz, 0.85-1.05 m).",
            tags=("varying_shoulders",),
        )
    )
    return out


def diag_half_deg() -> float:
    lo, hi = 10.0, 20.0
    for _ in range(100):
        d = 0.5 * (lo + hi)
        u = directions(np.radians([-d, d]), np.radians([-d, d]))
        ang = math.degrees(angle_between(u[0], u[1]))
        lo, hi = (d, hi) if ang < 40.0 else (lo, d)
    return 0.5 * (lo + hi)


def gaze_steps(pitch_c: float) -> np.ndarray:
    d = diag_half_deg()
    # (time, yaw, pitch) holds; a step = the previous direction until t, the new one from t + 1 ms
    plan = [
        (0.0, -20, 0, "hold"),
        (1.5, 20, 0, "step"),
        (3.0, -20, 0, "step"),
        (4.0, -20, 0, "hold"),
        (4.5, 0, -20, "glide"),
        (5.5, 0, 20, "step"),
        (7.0, 0, -20, "step"),
        (7.5, 0, -20, "hold"),
        (8.0, -d, -d, "glide"),
        (9.0, d, d, "step"),
        (10.5, -d, -d, "step"),
        (12.0, -d, -d, "hold"),
    ]
    rows: list[tuple[float, float, float]] = []
    prev: tuple[float, float] | None = None
    for t, yaw, pitch, kind in plan:
        if kind == "step":
            assert prev is not None, "a step follows a hold or a glide"
            rows.append((t, *prev))
            rows.append((t + 0.001, yaw, pitch))
        else:
            rows.append((t, yaw, pitch))
        prev = (yaw, pitch)
    a = np.array(rows, dtype=float)
    return from_eyes(a[:, 0], a[:, 1], a[:, 2] + pitch_c, np.ones(len(a)))


def pursuit_yaw_deg(t: np.ndarray, speed_deg_s: float, half_range_deg: float, turn_s: float) -> np.ndarray:
    """Back and forth at a constant angular speed within ±half_range_deg; the velocity is a clipped sinusoid, so
    each turnaround takes turn_s and is nearly a constant deceleration (the speed stays up between them, as in a
    pursuit experiment's ramps). Starts at -half_range_deg, turning."""
    fine = np.arange(0.0, t[-1] + 0.001, 0.0005)
    period = 4.0 * half_range_deg / speed_deg_s + turn_s
    yaw = np.zeros_like(fine)
    for _ in range(4):  # the peak-to-peak is linear in the period: a few secant steps
        gain = period / (math.pi * turn_s)
        v = speed_deg_s * np.clip(gain * np.sin(TAU * fine / period), -1.0, 1.0)
        yaw = np.cumsum(v) * 0.0005
        span = float(np.ptp(yaw[fine <= period]))
        period += 2.0 * (2.0 * half_range_deg - span) / speed_deg_s
    yaw = yaw - 0.5 * (yaw.max() + yaw.min())
    out: np.ndarray = np.interp(t, fine, yaw)
    return out


def eye_scenarios() -> list[Scenario]:
    """Issue 15 §2: smooth pursuit at 10, 20 and 40°/s (the 40° gaze shifts are gaze_steps_40's)."""
    out = []
    for speed in (10, 20, 40):
        t = grid(15.0, 0.01)
        yaw = pursuit_yaw_deg(t, float(speed), 20.0, 0.4)
        out.append(
            Scenario(
                name=f"pursuit_{speed}",
                duration_s=15.0,
                target_keys=from_eyes(t, yaw, np.zeros_like(t), np.ones_like(t)),
                shoulder_keys=fixed(0, 0),
                description=f"Level shoulders; the doll sweeps back and forth in yaw at eye level, 1 m from the eyes, "
                f"at a constant {speed}°/s (±{np.max(np.abs(yaw)):.0f}°, each turnaround 0.4 s of constant "
                "deceleration): smooth pursuit"
                + (", beyond the ~30°/s where pursuit saturates: catch-up saccades" if speed > 30 else "")
                + ".",
                tags=("pursuit",),
            )
        )
    return out


def smoothstep(x: np.ndarray) -> np.ndarray:
    c: np.ndarray = np.clip(x, 0.0, 1.0)
    out: np.ndarray = c * c * (3 - 2 * c)
    return out


def doll_face() -> Scenario:
    t = np.unique(np.round(np.concatenate([grid(25.0, 0.05), np.arange(600, 901) * 0.01]), 5))
    # eye level, 1 m ahead, a gentle sway (±1.5 cm at 0.15 Hz: < 0.015 m/s)
    x = np.full_like(t, 1.0)
    y = 0.015 * np.sin(TAU * 0.15 * t)
    z = np.zeros_like(t)
    # 6-9 s: shaken side to side, ±4 cm at 4.5 Hz, and ±1.5 cm up-down at 4.5 Hz
    shake = (t >= 6.0) & (t <= 9.0)
    ts = t[shake] - 6.0
    y[shake] += 0.04 * np.sin(TAU * 4.5 * ts)
    z[shake] += 0.01 * np.cos(TAU * 4.5 * ts)
    # 10-12 s: raised to 38° of elevation (0.8 m ahead), held until 17 s, lowered by 19 s
    up = smoothstep((t - 10.0) / 2.0) - smoothstep((t - 17.0) / 2.0)
    elev = math.radians(38.0)
    x = x + up * (0.8 * math.cos(elev) - 1.0)
    z = z + up * 0.8 * math.sin(elev)
    keys = np.round(np.column_stack([t, EYE[0] + x, EYE[1] + y, EYE[2] + z]), 5)
    return Scenario(
        name="doll_face",
        duration_s=25.0,
        target_keys=keys,
        shoulder_keys=fixed(0, 0),
        description="Level shoulders; the doll is held calmly at eye level 1 m ahead (0-6 s: pleasure), shaken "
        "±4 cm side to side (and ±1 cm up and down) at 4.5 Hz (6-9 s: anger), raised to 38° above the eye "
        "line and held (10-17 s: awe), "
        "brought back to eye level by 19 s and held calmly (pleasure).",
        tags=("face",),
        expect_expressions=((1.0, 6.0, "pleasure"), (6.5, 9.0, "anger"), (12.0, 17.0, "awe"), (20.0, 25.0, "pleasure")),
    )


WAGON_DT_S = 0.01
"""Key step of the wagon paths: linear keys every 10 ms, so a 10 ms control tick feels the path's mean
acceleration over it (a linear path accelerates only at its keys)."""


def envelope(t: np.ndarray, t0: float, t1: float, ramp_s: float) -> np.ndarray:
    """1 on [t0 + ramp, t1 - ramp], raised-cosine ramps to 0 at t0 and t1, 0 outside: paths start and end at rest."""
    up = np.clip((t - t0) / ramp_s, 0.0, 1.0)
    down = np.clip((t1 - t) / ramp_s, 0.0, 1.0)
    out: np.ndarray = 0.5 - 0.5 * np.cos(np.pi * np.minimum(up, down))
    return out


def second_difference(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The acceleration of a path sampled on a uniform grid (zero at its ends)."""
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / (t[1] - t[0]) ** 2
    return acc


def bumps(t: np.ndarray, t0: float, freqs: tuple[float, ...], peak_m_s2: float, seg_s: float) -> np.ndarray:
    """Vertical bumps: one windowed sinusoid per frequency, each scaled so its peak acceleration is peak_m_s2."""
    z = np.zeros_like(t)
    for i, f in enumerate(freqs):
        a, b = t0 + i * seg_s, t0 + (i + 1) * seg_s
        part = envelope(t, a, b, 0.4) * np.sin(TAU * f * (t - a))
        z += part * peak_m_s2 / float(np.max(np.abs(second_difference(t, part))))
    return z


def trapezoid_speed(t: np.ndarray, plan: list[tuple[float, float]], ramp_s: float = 0.1) -> np.ndarray:
    """Forward position of a wagon whose acceleration follows `plan` [(t_start, accel m/s²), ...] (each until the
    next; jerk-limited: the acceleration ramps over ramp_s)."""
    acc = np.zeros_like(t)
    for (ta, a), (tb, _) in zip(plan, [*plan[1:], (t[-1] + 1.0, 0.0)], strict=True):
        acc += a * np.clip((t - ta) / ramp_s, 0.0, 1.0) * np.clip((tb - t) / ramp_s, 0.0, 1.0)
    dt = t[1] - t[0]
    v = np.concatenate([[0.0], np.cumsum(acc[:-1]) * dt])
    x: np.ndarray = np.concatenate([[0.0], np.cumsum(v[:-1] + 0.5 * acc[:-1] * dt) * dt])
    return x


def carried_doll(t: np.ndarray, wagon: np.ndarray, yaw_amp: float, pitch_amp: float) -> np.ndarray:
    """The doll held in front of the head on the wagon (it moves with the base's translation), Lissajous in
    direction (0.1 / 0.15 Hz) 0.8-1.0 m from the eyes; keys every 20 ms."""
    step = 2
    tk = t[::step]
    rel = lissajous(float(t[-1]), yaw_amp, pitch_amp, step=float(tk[1] - tk[0]))
    keys = rel.copy()
    keys[:, 1:] = np.round(rel[:, 1:] + wagon[::step], 5)
    return keys


def wagon_keys(t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.round(np.column_stack([t, x, y, z]), 6)
    return out


def wagon_scenarios() -> list[Scenario]:
    """Issue 15 §1: the wagon shakes the base (driven through joints, so its accelerations reach the neck)."""
    out = []
    t = grid(20.0, WAGON_DT_S)
    zero = np.zeros_like(t)
    z = bumps(t, 1.5, (1.0, 2.0, 3.0, 4.0), 2.5, 4.0)
    base = wagon_keys(t, zero, zero, z)
    out.append(
        Scenario(
            name="wagon_bumps",
            duration_s=20.0,
            target_keys=carried_doll(t, base[:, 1:], 25.0, 10.0),
            shoulder_keys=fixed(0, 0),
            base_keys=base,
            description="Level shoulders on a wagon going over bumps: vertical oscillations at 1, 2, 3 and 4 Hz (4 s "
            "each from 1.5 s, raised-cosine onsets), each peaking at 2.5 m/s²; the doll, carried on the wagon, "
            "circles in front of the eyes (±25° yaw, ±10° pitch, 0.8-1.0 m).",
            tags=("wagon",),
        )
    )
    plan: list[tuple[float, float]] = []
    for k in range(3):
        t0 = 1.0 + 6.0 * k
        plan += [(t0, 3.0), (t0 + 0.5, 0.0), (t0 + 2.5, -3.0), (t0 + 3.0, 0.0)]
    x = trapezoid_speed(t, plan)
    base = wagon_keys(t, x, zero, zero)
    out.append(
        Scenario(
            name="wagon_braking",
            duration_s=20.0,
            target_keys=carried_doll(t, base[:, 1:], 25.0, 10.0),
            shoulder_keys=fixed(0, 0),
            base_keys=base,
            description="Level shoulders on a wagon that starts and brakes three times: +3 m/s² for 0.5 s to 1.5 m/s, "
            "2 s of cruising, -3 m/s² for 0.5 s to a stop, 3 s standing (jerk-limited over 0.1 s; 9 m in all); "
            "the doll, carried on the wagon, circles in front of the eyes (±25° yaw, ±10° pitch).",
            tags=("wagon",),
        )
    )
    env = envelope(t, 1.0, 19.0, 1.0)
    w1, w2 = TAU * 0.7, TAU * 1.1
    lateral = env * (0.6 * np.sin(w1 * t) / w1**2 + 0.4 * np.sin(w2 * t + 1.0) / w2**2)
    lateral *= 2.0 / float(np.max(np.abs(second_difference(t, lateral))))  # peak lateral acceleration 2 m/s²
    roll = np.round(-6.0 * lateral / float(np.max(np.abs(lateral))), 4)  # leaning with the sway, ±6°
    base = wagon_keys(t, zero, lateral, zero)
    out.append(
        Scenario(
            name="wagon_sway",
            duration_s=20.0,
            target_keys=carried_doll(t, base[:, 1:], 25.0, 10.0),
            shoulder_keys=np.column_stack([t, zero, roll]),
            base_keys=base,
            description="A wagon swaying side to side (0.7 and 1.1 Hz, peak lateral acceleration 2 m/s²) and rolling "
            "with it (±6°, the shoulders leaning into the sway); the doll, carried on the wagon, circles in front "
            "of the eyes (±25° yaw, ±10° pitch).",
            tags=("wagon",),
        )
    )
    out.append(wagon_ride())
    return out


def wagon_ride() -> Scenario:
    """30 s mixing the three with slowly varying shoulder tilts (within ±15°)."""
    t = grid(30.0, WAGON_DT_S)
    z = bumps(t, 2.0, (2.0, 3.5), 2.5, 4.0) + bumps(t, 18.0, (1.5, 3.0), 2.0, 4.0)
    plan = [(1.0, 3.0), (1.5, 0.0), (12.0, -3.0), (12.5, 0.0), (20.0, 2.0), (20.5, 0.0), (26.0, -2.0), (26.5, 0.0)]
    x = trapezoid_speed(t, plan)
    env = envelope(t, 9.0, 17.0, 1.0)
    w = TAU * 0.9
    y = env * np.sin(w * t) * 1.5 / w**2
    pitch = 12.0 * np.sin(TAU * 0.11 * t) * envelope(t, 0.0, 30.0, 2.0)
    roll = 10.0 * np.sin(TAU * 0.17 * t + 1.0) * envelope(t, 0.0, 30.0, 2.0) - 4.0 * y / (1.5 / w**2)
    base = wagon_keys(t, x, y, z)
    return Scenario(
        name="wagon_ride",
        duration_s=30.0,
        target_keys=carried_doll(t, base[:, 1:], 22.0, 8.0),
        shoulder_keys=np.round(np.column_stack([t, pitch, roll]), 4),
        base_keys=base,
        description="A 30 s wagon ride mixing the three: a start (+3 m/s²) and bumps at 2 and 3.5 Hz (2.5 m/s²), a "
        "sway (0.9 Hz, up to 1.6 m/s², leaning ±4°), braking (-3 m/s²), a second start and stop (±2 m/s²) and bumps "
        "at 1.5 and 3 Hz (2 m/s²), while the shoulders tilt slowly (pitch ±12° at 0.11 Hz, roll ±10° at 0.17 Hz); "
        "the doll, carried on the wagon, circles in front of the eyes (±22° yaw, ±8° pitch).",
        tags=("wagon", "varying_shoulders"),
    )


def main() -> None:
    check = "--check" in sys.argv
    for s in make():
        text = dumps_scenario(s)
        assert loads_scenario(text, s.name) == s
        path = OUT / f"{s.name}.json"
        if check:
            assert path.read_text() == text, f"{path} differs from the generator"
        else:
            OUT.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        rel = {e: s.relative_angles_deg(s.sample_times_s(), e) for e in ("neutral", "carried")}

        def ext(a: np.ndarray) -> str:
            return f"yaw [{a[:, 0].min():6.1f},{a[:, 0].max():5.1f}] pitch [{a[:, 1].min():6.1f},{a[:, 1].max():5.1f}]"

        print(
            f"{s.name:22s} {s.duration_s:4.0f}s keys {len(s.target_keys):4d} {len(text) / 1024:5.1f} kB  "
            f"neutral {ext(rel['neutral'])}  carried {ext(rel['carried'])}"
        )


if __name__ == "__main__":
    main()
