"""Gaze: where the target lies in the head's own frame, the look-ahead bound, and the eyes (paper §2.1).

The voluntary controller sees the target only through the head: its egocentric angular error (θe, φe) is the
direction from the eyes to the target expressed in the head frame, so no world knowledge enters. The head frame is
the head body's orientation relative to its neutral one (identity when the head faces world +x, upright), which is
the frame the training pairs use (`neckhead.data.pairs.egocentric_error`).

The eyes are kinematic: each physics step they turn toward the target in the skull frame within their range, at
most at saccade speed; as the head moves they counter-rotate (the vestibulo-ocular reflex), so gaze stays on the
target while the slower head catches up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from neckhead.biomech.frames import angle_between, direction_angles
from neckhead.biomech.model import NeckModel


def egocentric_error(head_rot: np.ndarray, eye_point_m: np.ndarray, target_m: np.ndarray) -> tuple[float, float]:
    """(θe, φe) radians of the target seen from the eyes, in the head frame `head_rot` (3x3, head axes as columns)."""
    return direction_angles(head_rot.T @ (np.asarray(target_m) - eye_point_m))


def clamp_error(theta_rad: float, phi_rad: float, bound_rad: float) -> tuple[float, float]:
    """Scale (θe, φe) down to the look-ahead bound, keeping its direction (the paper's bounded error input)."""
    norm = math.hypot(theta_rad, phi_rad)
    if norm <= bound_rad or norm == 0.0:
        return theta_rad, phi_rad
    scale = bound_rad / norm
    return theta_rad * scale, phi_rad * scale


@dataclass(frozen=True)
class EyeJoint:
    qpos_adr: int
    dof_adr: int
    low_rad: float
    high_rad: float


@dataclass(frozen=True)
class Eye:
    """One eye: its body, yaw (about skull z) and pitch (about skull -y) hinges."""

    body_id: int
    yaw: EyeJoint
    pitch: EyeJoint


def find_eyes(model: NeckModel) -> tuple[Eye, ...]:
    """The model's eyes (from its eye actuators' joints); none for a model without eyes (e.g. neck6d)."""
    m = model.mj
    joints: dict[int, dict[str, EyeJoint]] = {}
    for a in model.eye_actuator_ids:
        j = int(m.actuator_trnid[a, 0])
        name = m.joint(j).name
        kind = "yaw" if name.endswith("_yaw") else "pitch"
        lo, hi = (float(v) for v in m.jnt_range[j])
        joints.setdefault(int(m.jnt_bodyid[j]), {})[kind] = EyeJoint(
            int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]), lo, hi
        )
    return tuple(
        Eye(body, parts["yaw"], parts["pitch"])
        for body, parts in sorted(joints.items())
        if set(parts) == {"yaw", "pitch"}
    )


class Eyes:
    """Kinematic eyes that saccade to and fixate a target; also where gaze error is measured."""

    def __init__(self, model: NeckModel, saccade_speed_deg_s: float = 600.0, step_s: float | None = None) -> None:
        self.model = model
        self.eyes = find_eyes(model)
        self.max_step_rad = math.radians(saccade_speed_deg_s) * (step_s or model.mj.opt.timestep)
        d = mujoco.MjData(model.mj)
        mujoco.mj_kinematics(model.mj, d)
        self._head_rot0 = d.xmat[model.head_body_id].reshape(3, 3).copy()
        # eye centre offsets in the skull frame (the eyes sit on the skull)
        head_pos, head_rot = d.xpos[model.head_body_id], d.xmat[model.head_body_id].reshape(3, 3)
        self._eye_offsets = [head_rot.T @ (d.xpos[e.body_id] - head_pos) for e in self.eyes]
        self._eye_offset_mid = np.mean(self._eye_offsets, axis=0) if self.eyes else np.zeros(3)

    @property
    def has_eyes(self) -> bool:
        return bool(self.eyes)

    def head_frame(self, data: mujoco.MjData) -> np.ndarray:
        """The head's anatomical frame in the world (identity at the neutral posture)."""
        out: np.ndarray = data.xmat[self.model.head_body_id].reshape(3, 3) @ self._head_rot0.T
        return out

    def eye_point(self, data: mujoco.MjData) -> np.ndarray:
        """Midpoint of the eyes in the world (the head body's origin for a model without eyes)."""
        head_rot = data.xmat[self.model.head_body_id].reshape(3, 3)
        out: np.ndarray = data.xpos[self.model.head_body_id] + head_rot @ self._eye_offset_mid
        return out

    def track(self, data: mujoco.MjData, target_m: np.ndarray) -> bool:
        """Turn each eye toward the target (joint limits, saccade speed); True while any eye is still moving."""
        head_pos, head_rot = data.xpos[self.model.head_body_id], data.xmat[self.model.head_body_id].reshape(3, 3)
        moving = False
        for eye, offset in zip(self.eyes, self._eye_offsets, strict=True):
            local = head_rot.T @ (target_m - head_pos) - offset
            yaw, pitch = direction_angles(local)
            for joint, want in ((eye.yaw, yaw), (eye.pitch, pitch)):
                want = min(max(want, joint.low_rad), joint.high_rad)
                now = float(data.qpos[joint.qpos_adr])
                step = want - now
                if abs(step) > self.max_step_rad:
                    step = math.copysign(self.max_step_rad, step)
                    moving = True
                data.qpos[joint.qpos_adr] = now + step
                data.qvel[joint.dof_adr] = 0.0
        return moving

    def aim_at(self, data: mujoco.MjData, target_m: np.ndarray) -> None:
        """Put the eyes on the target at once (initial condition)."""
        saved, self.max_step_rad = self.max_step_rad, math.inf
        try:
            self.track(data, target_m)
        finally:
            self.max_step_rad = saved

    def gaze_error_rad(self, data: mujoco.MjData, target_m: np.ndarray) -> float:
        """Mean over the eyes of the angle between each eye's axis and its line to the target (head axis if none)."""
        if not self.eyes:
            return angle_between(self.head_frame(data)[:, 0], target_m - self.eye_point(data))
        total = 0.0
        for eye in self.eyes:
            axis = data.xmat[eye.body_id].reshape(3, 3)[:, 0]
            total += angle_between(axis, target_m - data.xpos[eye.body_id])
        return total / len(self.eyes)
