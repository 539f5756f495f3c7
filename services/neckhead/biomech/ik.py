"""Numeric inverse kinematics on a compiled model: a head orientation -> the neck's joint configuration.

Head orientation is (yaw, pitch) of the head's forward axis relative to the shoulder base, with no roll relative
to it (`neckhead.biomech.frames.head_quat`). `NumericIK` works on any model: damped least squares on the
head-orientation error over the chain's independent coordinates, respecting joint couplings (bring-your-own-model).
Anatomy models use the exact rotation-vector split, `neckhead.biomech.split_ik.SplitIK`, which needs no compiled
model; `PoseRangeError` is re-exported here because every IK refusal is one.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from neckhead.biomech.frames import head_quat, rotation_angle
from neckhead.biomech.model import JNT_BALL, NeckModel
from neckhead.biomech.split_ik import PoseRangeError as PoseRangeError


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
            if m.jnt_type[j] == JNT_BALL:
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
            raise PoseRangeError(
                f"numeric IK did not converge for yaw={math.degrees(yaw_rad):.2f} deg, "
                f"pitch={math.degrees(pitch_rad):.2f} deg (error {np.linalg.norm(err):.2e} rad)"
            )
        self._check_limits(d.qpos)
        return np.array(d.qpos, dtype=np.float64)

    def _apply(self, qpos: np.ndarray, step: np.ndarray) -> None:
        col = 0
        for kind, qa, _ in self._columns:
            if kind == "ball":
                mujoco.mju_quatIntegrate(qpos[qa : qa + 4], step[col : col + 3], 1.0)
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
            if m.jnt_type[j] == JNT_BALL:
                angle = rotation_angle(qpos[qa : qa + 4])
                if angle > hi:
                    raise PoseRangeError(
                        f"pose outside the model's range: joint {m.joint(j).name!r} at "
                        f"{math.degrees(angle):.2f} deg exceeds its {math.degrees(hi):.2f} deg cone"
                    )
            elif not lo - 1e-9 <= qpos[qa] <= hi + 1e-9:
                raise PoseRangeError(
                    f"pose outside the model's range: joint {m.joint(j).name!r} at "
                    f"{qpos[qa]:.4f} rad is outside [{lo:.4f}, {hi:.4f}]"
                )
