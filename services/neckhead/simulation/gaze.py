"""Gaze: where the target lies in the head's own frame, the look-ahead bound, and the eyes (paper §2.1).

The voluntary controller sees the target only through the head: its egocentric angular error (θe, φe) is the
direction from the eyes to the target expressed in the head frame, so no world knowledge enters. The head frame is
the head body's orientation relative to its neutral one (identity when the head faces world +x, upright), which is
the frame the training pairs use (`neckhead.data.pairs.egocentric_error`).

The eyes are driven by an oculomotor model (`neckhead.simulation.oculomotor`): saccades on the human main sequence
after a reaction time, smooth pursuit with its latency and gain, and the vestibulo-ocular reflex from the skull's
gyro (`names.HEAD_GYRO`), never from the head's true orientation. What the model sees of the target is vision: its
direction from the eyes in the skull frame. The model moves one cyclopean eye; each eye adds its own geometric
vergence (the small angle between its line to the target and the midpoint's), and is clamped to its joint range.
Their joint angles are set each physics step (kinematically: the eye muscles are not simulated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from neckhead.biomech import names
from neckhead.biomech.frames import angle_between, direction_angles
from neckhead.biomech.model import NeckModel
from neckhead.simulation.oculomotor import Oculomotor, OculomotorSettings, Saccade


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
    """The eyes of a model, moved by the oculomotor model toward a target; also where gaze error is measured."""

    def __init__(
        self, model: NeckModel, settings: OculomotorSettings | None = None, step_s: float | None = None
    ) -> None:
        self.model = model
        self.eyes = find_eyes(model)
        self.settings = settings or OculomotorSettings()
        self.step_s = step_s or float(model.mj.opt.timestep)
        m = model.mj
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        self._head_rot0 = d.xmat[model.head_body_id].reshape(3, 3).copy()
        # eye centre offsets in the skull frame (the eyes sit on the skull)
        head_pos, head_rot = d.xpos[model.head_body_id], d.xmat[model.head_body_id].reshape(3, 3)
        self._eye_offsets = [head_rot.T @ (d.xpos[e.body_id] - head_pos) for e in self.eyes]
        self._eye_offset_mid = np.mean(self._eye_offsets, axis=0) if self.eyes else np.zeros(3)
        self._sight_origins = np.array([self._eye_offset_mid, *self._eye_offsets])
        """The cyclopean eye's and each eye's centre in the skull frame: one subtraction per step gives all lines."""
        self._joints = [(e.yaw, e.pitch) for e in self.eyes]
        self._rows = [
            (y.qpos_adr, y.dof_adr, y.low_rad, y.high_rad, p.qpos_adr, p.dof_adr, p.low_rad, p.high_rad)
            for y, p in self._joints
        ]
        """Each eye's joint addresses and limits as plain numbers (`_write` runs every physics step)."""
        # the cyclopean eye's range: where both eyes can go
        yaw_range = (
            max((e.yaw.low_rad for e in self.eyes), default=0.0),
            min((e.yaw.high_rad for e in self.eyes), default=0.0),
        )
        pitch_range = (
            max((e.pitch.low_rad for e in self.eyes), default=0.0),
            min((e.pitch.high_rad for e in self.eyes), default=0.0),
        )
        self.oculomotor = Oculomotor(self.settings, self.step_s, yaw_range, pitch_range)
        gyro = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, names.HEAD_GYRO)
        self._gyro_adr = int(m.sensor_adr[gyro]) if gyro >= 0 else -1
        self._omega = np.zeros(6)
        self.gyro_source = "gyro" if gyro >= 0 else "head body velocity (the model has no gyro)"
        """Where the VOR's head velocity comes from: the skull's gyro, or for a model without one its true velocity."""

    @property
    def has_eyes(self) -> bool:
        return bool(self.eyes)

    @property
    def saccades(self) -> list[Saccade]:
        """The saccades launched since the last `aim_at`."""
        return self.oculomotor.saccades

    def head_frame(self, data: mujoco.MjData) -> np.ndarray:
        """The head's anatomical frame in the world (identity at the neutral posture)."""
        out: np.ndarray = data.xmat[self.model.head_body_id].reshape(3, 3) @ self._head_rot0.T
        return out

    def eye_point(self, data: mujoco.MjData) -> np.ndarray:
        """Midpoint of the eyes in the world (the head body's origin for a model without eyes)."""
        head_rot = data.xmat[self.model.head_body_id].reshape(3, 3)
        out: np.ndarray = data.xpos[self.model.head_body_id] + head_rot @ self._eye_offset_mid
        return out

    def head_angular_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """The head's angular velocity (rad/s) in the skull frame as sensed: the gyro's last reading."""
        if self._gyro_adr >= 0:
            out: np.ndarray = data.sensordata[self._gyro_adr : self._gyro_adr + 3]
            return out
        mujoco.mj_objectVelocity(self.model.mj, data, mujoco.mjtObj.mjOBJ_BODY, self.model.head_body_id, self._omega, 1)
        return self._omega[:3]

    def _target_local(self, data: mujoco.MjData, target_m: np.ndarray) -> np.ndarray:
        head_pos, head_rot = data.xpos[self.model.head_body_id], data.xmat[self.model.head_body_id].reshape(3, 3)
        out: np.ndarray = head_rot.T @ (np.asarray(target_m) - head_pos)
        return out

    def _sight_angles(self, local: np.ndarray) -> list[tuple[float, float]]:
        """(yaw, pitch) of the target from the cyclopean eye, then from each eye, in the skull frame (what
        `direction_angles` gives for each line, on plain floats)."""
        atan2, hypot = math.atan2, math.hypot
        return [(atan2(y, x), atan2(z, hypot(x, y))) for x, y, z in (local - self._sight_origins).tolist()]

    def _write(self, data: mujoco.MjData, sight: list[tuple[float, float]]) -> None:
        """Each eye: the cyclopean angles plus its own vergence toward the target, within its range."""
        om_yaw, om_pitch = self.oculomotor.yaw, self.oculomotor.pitch
        qpos, qvel = data.qpos, data.qvel
        yaw_mid, pitch_mid = sight[0]
        # min(max(x, lo), hi) written out: the same float (NaN and ±0 included), without two builtin calls
        for (qy, vy, y_lo, y_hi, qp, vp, p_lo, p_hi), (yaw_i, pitch_i) in zip(self._rows, sight[1:], strict=True):
            y = om_yaw + yaw_i - yaw_mid
            y = y_lo if y_lo > y else y
            qpos[qy] = y_hi if y_hi < y else y
            qvel[vy] = 0.0
            p = om_pitch + pitch_i - pitch_mid
            p = p_lo if p_lo > p else p
            qpos[qp] = p_hi if p_hi < p else p
            qvel[vp] = 0.0

    def track(self, data: mujoco.MjData, target_m: np.ndarray) -> bool:
        """One physics step of the oculomotor model toward the target; True while a gaze shift is under way (a
        saccade programmed within its latency, or in flight)."""
        if not self.eyes:
            return False
        head = self.model.head_body_id
        local = data.xmat[head].reshape(3, 3).T @ (target_m - data.xpos[head])  # as `_target_local`
        sight = self._sight_angles(local)
        om = self.oculomotor
        om.step(sight[0], self.head_angular_velocity(data))
        self._write(data, sight)
        return om.gaze_shift

    def aim_at(self, data: mujoco.MjData, target_m: np.ndarray) -> None:
        """Put the eyes on the target at once, at rest, with a still past (initial condition)."""
        if not self.eyes:
            return
        sight = self._sight_angles(self._target_local(data, target_m))
        self.oculomotor.reset(*sight[0])
        self._write(data, sight)

    def gaze_error_rad(self, data: mujoco.MjData, target_m: np.ndarray) -> float:
        """Mean over the eyes of the angle between each eye's axis and its line to the target (head axis if none)."""
        if not self.eyes:
            return angle_between(self.head_frame(data)[:, 0], target_m - self.eye_point(data))
        total = 0.0
        for eye in self.eyes:
            axis = data.xmat[eye.body_id].reshape(3, 3)[:, 0]
            total += angle_between(axis, target_m - data.xpos[eye.body_id])
        return total / len(self.eyes)
