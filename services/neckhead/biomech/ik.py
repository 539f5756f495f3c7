"""Inverse kinematics: a head orientation -> the neck's joint configuration.

Head orientation is (yaw, pitch) of the head's forward axis relative to the shoulder base, with no roll
relative to it: R = Rz(yaw) · Ry(-pitch) (positive pitch looks up). Two solvers:

* `SplitIK` (anatomy models): the head's rotation vector is split over the 8 levels with published per-level,
  per-axis fractions (a rotation-vector split, not Euler angles, which flip near 85°); the top joint closes
  the chain exactly.
* `NumericIK` (any model): damped least squares on the head-orientation error over the chain's independent
  coordinates, respecting joint couplings (bring-your-own-model).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from neckhead.errors import NeckheadError

if TYPE_CHECKING:
    from neckhead.biomech.anatomy import Anatomy, Joint
    from neckhead.biomech.model import NeckModel

_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class PoseRangeError(NeckheadError, ValueError):
    """A requested pose lies outside the model's range of motion (or is not finite)."""


def head_quat(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """Head orientation relative to the base: yaw about z, then pitch (up positive) about -y."""
    qz = np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])
    qy = np.array([math.cos(-pitch_rad / 2), 0.0, math.sin(-pitch_rad / 2), 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qy)
    return out


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle (rad) of the rotation between two orientations."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


def forward_angles(direction: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) in radians of a forward-axis direction vector."""
    x, y, z = (float(v) for v in direction)
    return math.atan2(y, x), math.atan2(z, math.hypot(x, y))


def chain_order(anatomy: Anatomy) -> list[Joint]:
    """The anatomy's joints from the base up (by depth of their body in the tree)."""
    parents = {b.name: b.parent for b in anatomy.bodies}

    def depth(body: str) -> int:
        return 0 if parents[body] == "world" else 1 + depth(parents[body])

    return sorted(anatomy.joints, key=lambda j: depth(j.body))


def check_head_range(anatomy: Anatomy, yaw_rad: float, pitch_rad: float) -> None:
    """Raise PoseRangeError for non-finite angles or angles outside the anatomy's head range."""
    if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
        raise PoseRangeError(f"head angles must be finite, got yaw={yaw_rad}, pitch={pitch_rad}")
    hr = anatomy.head_range
    yaw_deg, pitch_deg = math.degrees(yaw_rad), math.degrees(pitch_rad)
    if abs(yaw_deg) > hr.yaw_deg + 1e-9:
        raise PoseRangeError(f"yaw {yaw_deg:.3f} deg is outside the model's range ±{hr.yaw_deg:g} deg")
    if not -hr.pitch_down_deg - 1e-9 <= pitch_deg <= hr.pitch_up_deg + 1e-9:
        raise PoseRangeError(f"pitch {pitch_deg:.3f} deg is outside the model's range "
                             f"[-{hr.pitch_down_deg:g}, {hr.pitch_up_deg:g}] deg")


class SplitIK:
    """Rotation-vector split over the levels of an anatomy model (fast, exact head orientation)."""

    def __init__(self, anatomy: Anatomy) -> None:
        self.anatomy = anatomy
        self.joints = chain_order(anatomy)
        self.fractions = np.array([[j.ik_fraction.roll, j.ik_fraction.pitch, j.ik_fraction.yaw] for j in self.joints])
        self._vel = np.zeros(3)
        self._acc = np.zeros(4)
        self._tmp = np.zeros(4)

    def solve(self, yaw_rad: float, pitch_rad: float) -> np.ndarray:
        """Joint quaternions (n_levels, 4), bottom up, whose product is exactly head_quat(yaw, pitch)."""
        check_head_range(self.anatomy, yaw_rad, pitch_rad)
        return self._split(yaw_rad, pitch_rad)

    def _split(self, yaw_rad: float, pitch_rad: float) -> np.ndarray:
        target = head_quat(yaw_rad, pitch_rad)
        rotvec = self._vel
        mujoco.mju_quat2Vel(rotvec, target, 1.0)
        quats = np.empty((len(self.joints), 4))
        acc = self._acc
        acc[:] = _IDENTITY
        for k in range(len(self.joints) - 1):
            q = quats[k]
            q[:] = _IDENTITY
            mujoco.mju_quatIntegrate(q, self.fractions[k] * rotvec, 1.0)
            mujoco.mju_mulQuat(self._tmp, acc, q)
            acc[:] = self._tmp
        mujoco.mju_negQuat(self._tmp, acc)
        mujoco.mju_mulQuat(quats[-1], self._tmp, target)
        return quats


def split_head_rotation(anatomy: Anatomy, yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """Per-level quaternions (bottom up, `chain_order`) for a head orientation; no range check."""
    return SplitIK(anatomy)._split(yaw_rad, pitch_rad)


class NumericIK:
    """Damped least squares on the head-orientation error, over the chain's independent coordinates."""

    def __init__(self, model: NeckModel, damping: float = 1e-3, tol_rad: float = 1e-10, max_iter: int = 200) -> None:
        self.model = model
        self.damping = damping
        self.tol_rad = tol_rad
        self.max_iter = max_iter
        m = model.mj
        self.data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, self.data)
        # The reference frame is the world frame at the neutral posture, carried by the base: a base whose
        # own frame is rotated (neck6d's OpenSim y-up frame) still gets yaw about world z, pitch about world y.
        self._base0_inv = np.zeros(4)
        mujoco.mju_negQuat(self._base0_inv, self.data.xquat[model.base_body_id])
        self._head0_inv = np.zeros(4)
        mujoco.mju_negQuat(self._head0_inv, self.data.xquat[model.head_body_id])
        self._columns: list[tuple[str, int, int]] = []  # (kind, qpos address, joint id)
        independent = set(int(a) for a in model.independent_qadr)
        for j in model.chain_joint_ids:
            qa = int(m.jnt_qposadr[j])
            if m.jnt_type[j] == _BALL:
                self._columns.append(("ball", qa, j))
            elif qa in independent:
                self._columns.append(("hinge", qa, j))
        self._jacr = np.zeros((3, m.nv))

    def _anatomical_base_quat(self, data: mujoco.MjData) -> np.ndarray:
        """The base's anatomical frame in the world: x forward, z up at the neutral posture."""
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, data.xquat[self.model.base_body_id], self._base0_inv)
        return out

    def relative_head_quat(self, data: mujoco.MjData) -> np.ndarray:
        """Head orientation relative to the base's anatomical frame, identity at the neutral posture."""
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, self._anatomical_base_quat(data))
        tmp = np.zeros(4)
        mujoco.mju_mulQuat(tmp, inv, data.xquat[self.model.head_body_id])
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, tmp, self._head0_inv)
        return out

    def solve(self, yaw_rad: float, pitch_rad: float, qpos_init: np.ndarray | None = None) -> np.ndarray:
        """Full qpos reaching head_quat(yaw, pitch) relative to the base; PoseRangeError if out of range."""
        if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
            raise PoseRangeError(f"head angles must be finite, got yaw={yaw_rad}, pitch={pitch_rad}")
        m, d, model = self.model.mj, self.data, self.model
        d.qpos[:] = m.qpos0 if qpos_init is None else qpos_init
        target = head_quat(yaw_rad, pitch_rad)
        err = np.zeros(3)
        inv = np.zeros(4)
        diff = np.zeros(4)
        for _ in range(self.max_iter):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            current = self.relative_head_quat(d)
            mujoco.mju_negQuat(inv, current)
            mujoco.mju_mulQuat(diff, target, inv)
            mujoco.mju_quat2Vel(err, diff, 1.0)  # error rotation, base frame
            if float(np.linalg.norm(err)) < self.tol_rad:
                break
            mujoco.mj_jacBody(m, d, None, self._jacr, model.head_body_id)
            base_rot = np.zeros(9)
            mujoco.mju_quat2Mat(base_rot, self._anatomical_base_quat(d))
            jac = base_rot.reshape(3, 3).T @ self._jacr[:, model.neck_dofs] @ model.coupling_matrix(d.qpos)
            step = jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(3), err)
            self._apply(d.qpos, step)
        else:
            raise PoseRangeError(f"numeric IK did not converge for yaw={math.degrees(yaw_rad):.2f} deg, "
                                 f"pitch={math.degrees(pitch_rad):.2f} deg (error {np.linalg.norm(err):.2e} rad)")
        self._check_limits(d.qpos)
        return np.array(d.qpos, dtype=np.float64)

    def _apply(self, qpos: np.ndarray, step: np.ndarray) -> None:
        col = 0
        for kind, qa, _ in self._columns:
            if kind == "ball":
                mujoco.mju_quatIntegrate(qpos[qa:qa + 4], step[col:col + 3], 1.0)
                col += 3
            else:
                qpos[qa] += step[col]
                col += 1
        self.model.apply_couplings(qpos)

    def _check_limits(self, qpos: np.ndarray) -> None:
        m = self.model.mj
        for _, qa, j in self._columns:
            if not m.jnt_limited[j]:
                continue
            lo, hi = m.jnt_range[j]
            if m.jnt_type[j] == _BALL:
                angle = 2 * math.acos(min(1.0, abs(float(qpos[qa]))))
                if angle > hi:
                    raise PoseRangeError(f"pose outside the model's range: joint {m.joint(j).name!r} at "
                                         f"{math.degrees(angle):.2f} deg exceeds its {math.degrees(hi):.2f} deg cone")
            elif not lo - 1e-9 <= qpos[qa] <= hi + 1e-9:
                raise PoseRangeError(f"pose outside the model's range: joint {m.joint(j).name!r} at "
                                     f"{qpos[qa]:.4f} rad is outside [{lo:.4f}, {hi:.4f}]")
