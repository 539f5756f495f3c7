"""The low-level controller of the paper: a spinal stretch reflex on every muscle, and holding a pose with it.

The minimum-||a||² equilibrium is exact but unstable open loop: gravity's negative stiffness beats the
muscles' own at minimal co-contraction, so a tiny kick makes the head fall. The reflex adds, every physics
step,

    u = clip(a_voluntary + kp · (l̃ − l̃_desired) + kd · dl̃/dt, 0, 1)

with l̃ the muscle length normalized by its optimal fibre length (MuJoCo's L0), against the lengths at the
desired pose. A stretched muscle contracts more; a lengthening one too (the velocity term is the damping
that the 10–40 ms activation lag needs).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from neckhead.biomech.frames import quat_angle
from neckhead.biomech.model import NeckModel


@dataclass(frozen=True)
class ReflexGains:
    """Gains in activation per normalized length and per normalized length/s (docs/architecture.md §5: kp 20–50, kd
    1–2).

    Defaults measured in `bench statics` (hold section) on neck72 and neck6d at 1 ms steps.
    """

    kp: float = 20.0
    kd: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kp) and math.isfinite(self.kd)) or self.kp < 0 or self.kd < 0:
            raise ValueError(f"reflex gains must be finite and >= 0, got kp={self.kp}, kd={self.kd}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def optimal_lengths(model: NeckModel) -> np.ndarray:
    """MuJoCo's L0 of each muscle: length range span over operating-range span (the engine's own mapping)."""
    m = model.mj
    ids = model.muscle_ids
    lr = m.actuator_lengthrange[ids]
    rng = m.actuator_gainprm[ids, :2]
    return np.asarray((lr[:, 1] - lr[:, 0]) / (rng[:, 1] - rng[:, 0]))


class StretchReflex:
    """Computes muscle controls from the current lengths and velocities against a length setpoint."""

    def __init__(self, model: NeckModel, gains: ReflexGains | None = None) -> None:
        self.model = model
        self.gains = gains or ReflexGains()
        self.inv_l0 = 1.0 / optimal_lengths(model)
        self.setpoint = np.zeros(model.n_muscles)
        self.voluntary = np.zeros(model.n_muscles)
        ids = np.asarray(model.muscle_ids)
        consecutive = len(ids) > 0 and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids)))
        self._ids: slice | np.ndarray = slice(int(ids[0]), int(ids[0]) + len(ids)) if consecutive else ids
        self._stretch = np.zeros(model.n_muscles)
        self._rate = np.zeros(model.n_muscles)

    def set_target(self, voluntary: np.ndarray, desired_lengths: np.ndarray) -> None:
        self.voluntary = np.asarray(voluntary, dtype=np.float64).copy()
        self.setpoint = np.asarray(desired_lengths, dtype=np.float64) * self.inv_l0

    def control(self, data: mujoco.MjData) -> np.ndarray:
        """The controls now, a new array (`apply` writes the same floats into `data.ctrl`)."""
        return self._compute(data, np.empty(len(self.inv_l0)))

    def apply(self, data: mujoco.MjData) -> None:
        """Write the controls into `data.ctrl` (every physics step, between `mj_step1` and `mj_step2`)."""
        if isinstance(self._ids, slice):
            self._compute(data, data.ctrl[self._ids])
        else:
            data.ctrl[self._ids] = self.control(data)

    def _compute(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """clip(a_vol + kp·(l·L0⁻¹ − l̃_d) + kd·(v·L0⁻¹), 0, 1) into `out`, one operation at a time in the order
        the formula reads (the same floats as the plain numpy expression) on preallocated buffers: at 72 muscles
        numpy's per-call cost and its temporaries, not the arithmetic, are what a physics step pays."""
        ids, stretch, rate = self._ids, self._stretch, self._rate
        np.multiply(data.actuator_length[ids], self.inv_l0, out=stretch)
        np.subtract(stretch, self.setpoint, out=stretch)
        np.multiply(data.actuator_velocity[ids], self.inv_l0, out=rate)
        np.multiply(self.gains.kp, stretch, out=stretch)
        np.add(self.voluntary, stretch, out=stretch)
        np.multiply(self.gains.kd, rate, out=rate)
        np.add(stretch, rate, out=stretch)
        np.maximum(stretch, 0.0, out=stretch)
        np.minimum(stretch, 1.0, out=out)
        return out


@dataclass
class HoldResult:
    """Head drift after holding a solved pose: angle between the head's orientation and the solved one."""

    final_drift_deg: float
    peak_drift_deg: float
    diverged: bool


def hold_pose(
    model: NeckModel,
    qpos: np.ndarray,
    activations: np.ndarray,
    *,
    shoulder_pitch_rad: float = 0.0,
    shoulder_roll_rad: float = 0.0,
    duration_s: float = 2.0,
    kick_qvel: np.ndarray | None = None,
    reflex: StretchReflex | None = None,
    data: mujoco.MjData | None = None,
) -> HoldResult:
    """Simulate from a solved pose (act = a*, optional joint-velocity kick) with the reflex on or off."""
    m = model.mj
    d = data if data is not None else mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[:] = qpos
    model.set_shoulder_tilt(d, shoulder_pitch_rad, shoulder_roll_rad)
    ids = model.muscle_ids
    d.act[model.mj.actuator_actadr[ids]] = activations
    d.ctrl[ids] = activations
    for a in model.eye_actuator_ids:  # eyes hold their angle
        d.ctrl[a] = d.qpos[m.jnt_qposadr[m.actuator_trnid[a, 0]]]
    mujoco.mj_forward(m, d)
    target = d.xquat[model.head_body_id].copy()
    if reflex is not None:
        reflex.set_target(activations, d.actuator_length[ids])
    if kick_qvel is not None:
        d.qvel[model.neck_dofs] = kick_qvel
    peak = 0.0
    angle = 0.0
    steps = round(duration_s / m.opt.timestep)
    for _ in range(steps):
        mujoco.mj_step1(m, d)  # positions and velocities of this step, then the reflex reads them
        if reflex is not None:
            reflex.apply(d)
        mujoco.mj_step2(m, d)
        angle = quat_angle(d.xquat[model.head_body_id], target)
        if not math.isfinite(angle) or not np.all(np.isfinite(d.qpos)):
            return HoldResult(float("nan"), float("nan"), True)
        peak = max(peak, angle)
    return HoldResult(math.degrees(angle), math.degrees(peak), False)
