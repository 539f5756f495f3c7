"""Every angle and frame convention of neckhead, in one place (docs/architecture.md); numpy only.

World frame: x forward, y left, z up, origin at the shoulder-base pivot. A direction's yaw θ turns about +z
(positive to the left), its pitch φ is its elevation (positive up): d = (cosφ cosθ, cosφ sinθ, sinφ); the angles
are unique for |φ| < 90°. A head orientation (yaw, pitch) relative to the base has no roll: R = R_z(yaw) · R_y(-pitch)
carries the forward axis +x to d(yaw, pitch). The shoulder base's orientation in the world is
R = R_y(pitch) · R_x(roll) (world from base): positive pitch tips its top forward, positive roll raises the left
shoulder. Quaternions are MuJoCo's (w, x, y, z). Angles are radians.

The scalar functions (floats, `math`) serve the per-step paths of the loop and the IK, where array overhead would
dominate; the vectorized ones (numpy, on the last axis) serve scenario checks and tilt sweeps. Each keeps the exact
arithmetic of the code it replaced, so results are bit-identical (a scalar and a vectorized result may differ in
the last bit: `math` and numpy round sin/cos separately).
"""

from __future__ import annotations

import math

import numpy as np

# --- directions ---------------------------------------------------------------------------------------------


def direction(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """Unit vector (3,) of a yaw and a pitch."""
    cp = math.cos(pitch_rad)
    return np.array([cp * math.cos(yaw_rad), cp * math.sin(yaw_rad), math.sin(pitch_rad)])


def directions(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """Unit vectors (..., 3) of yaw and pitch arrays (broadcast)."""
    th, ph = np.asarray(yaw_rad, dtype=np.float64), np.asarray(pitch_rad, dtype=np.float64)
    out: np.ndarray = np.stack(
        np.broadcast_arrays(np.cos(ph) * np.cos(th), np.cos(ph) * np.sin(th), np.sin(ph)), axis=-1
    )
    return out


def direction_angles(v: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) of a direction vector of any length (not normalized first: atan2 needs no unit vector)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return math.atan2(y, x), math.atan2(z, math.hypot(x, y))


def directions_angles(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(yaw, pitch) arrays (...) of direction vectors (..., 3)."""
    v = np.asarray(v, dtype=np.float64)
    yaw: np.ndarray = np.arctan2(v[..., 1], v[..., 0])
    pitch: np.ndarray = np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))
    return yaw, pitch


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle in [0, π] between two vectors: atan2(|a × b|, a · b), exact near 0 and π where acos is not."""
    ax, ay, az = float(a[0]), float(a[1]), float(a[2])
    bx, by, bz = float(b[0]), float(b[1]), float(b[2])
    cross = math.sqrt((ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2)
    return math.atan2(cross, ax * bx + ay * by + az * bz)


def angles_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (...) in [0, π] between vectors (..., 3), as `angle_between`."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    out: np.ndarray = np.arctan2(cross, np.sum(a * b, axis=-1))
    return out


# --- orientations -------------------------------------------------------------------------------------------


def head_quat(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """Head orientation relative to the base, R_z(yaw) · R_y(-pitch), as a quaternion (the product written out)."""
    cz, sz = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cy, sy = math.cos(-pitch_rad / 2), math.sin(-pitch_rad / 2)
    return np.array([cz * cy, -sz * sy, cz * sy, sz * cy])


def base_quat(pitch_rad: float, roll_rad: float) -> np.ndarray:
    """The shoulder base's world orientation, R_y(pitch) · R_x(roll), as a quaternion (the product written out)."""
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    return np.array([cp * cr, cp * sr, sp * cr, -sp * sr])


def base_rotation(pitch_rad: float, roll_rad: float) -> np.ndarray:
    """The shoulder base's world orientation R_y(pitch) · R_x(roll) as a 3x3 matrix (world from base)."""
    cp, sp, cr, sr = math.cos(pitch_rad), math.sin(pitch_rad), math.cos(roll_rad), math.sin(roll_rad)
    return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])


def base_rotations(pitch_rad: np.ndarray, roll_rad: np.ndarray) -> np.ndarray:
    """`base_rotation` of pitch and roll arrays (k,): (k, 3, 3)."""
    pitch, roll = np.asarray(pitch_rad, dtype=np.float64), np.asarray(roll_rad, dtype=np.float64)
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    zero = np.zeros_like(cp * cr)
    rot: np.ndarray = np.stack(
        [
            np.stack(np.broadcast_arrays(cp, sp * sr, sp * cr), axis=-1),
            np.stack(np.broadcast_arrays(zero, cr, -sr), axis=-1),
            np.stack(np.broadcast_arrays(-sp, cp * sr, cp * cr), axis=-1),
        ],
        axis=-2,
    )
    return rot


def world_to_base(vectors: np.ndarray, pitch_rad: np.ndarray, roll_rad: np.ndarray) -> np.ndarray:
    """World vectors (..., 3) in the base frame: R^T v = R_x(-roll) · R_y(-pitch) · v, per row."""
    v = np.asarray(vectors, dtype=np.float64)
    cp, sp, cr, sr = np.cos(pitch_rad), np.sin(pitch_rad), np.cos(roll_rad), np.sin(roll_rad)
    x1, y1, z1 = cp * v[..., 0] - sp * v[..., 2], v[..., 1], sp * v[..., 0] + cp * v[..., 2]
    out: np.ndarray = np.stack(np.broadcast_arrays(x1, cr * y1 + sr * z1, -sr * y1 + cr * z1), axis=-1)
    return out


def base_to_world(vectors: np.ndarray, pitch_rad: np.ndarray, roll_rad: np.ndarray) -> np.ndarray:
    """Base-frame vectors (..., 3) in the world: R v = R_y(pitch) · R_x(roll) · v, per row."""
    v = np.asarray(vectors, dtype=np.float64)
    cp, sp, cr, sr = np.cos(pitch_rad), np.sin(pitch_rad), np.cos(roll_rad), np.sin(roll_rad)
    x1, y1, z1 = v[..., 0], cr * v[..., 1] - sr * v[..., 2], sr * v[..., 1] + cr * v[..., 2]
    out: np.ndarray = np.stack(np.broadcast_arrays(cp * x1 + sp * z1, y1, -sp * x1 + cp * z1), axis=-1)
    return out


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle of the rotation between two orientations (unit quaternions; q and -q are the same orientation)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


def rotation_angle(quat: np.ndarray) -> float:
    """Angle of the rotation of a unit quaternion (a ball joint's deflection from its reference)."""
    return 2.0 * math.acos(min(1.0, abs(float(quat[0]))))
