"""Moving the driven shoulder base along a path, so that the wagon's accelerations reach the neck (docs/model.md).

The driven-base variant of a model (`NeckModel.driven_base`) has its base on five joints: slides x, y, z and
hinges pitch, roll (`names.BASE_JOINTS`). Every physics step, between `mj_step1` and `mj_step2`, `BaseDrive.apply`
writes the generalized force on those joints that gives them the path's acceleration (computed torque):

    u = [M · q̈*]_base + c_base − f_passive,base      q̈* = a_ff + ω² (p − q) + 2ω (v_ref − q̇)   (base rows)

with M the engine's mass matrix (the base rows, coupled to the neck through the previous step's neck
accelerations), c the bias force (gravity and Coriolis), a_ff the path's second difference at the physics step and
v_ref its backward difference: exactly what MuJoCo's semi-implicit Euler step needs to land on the next path point.
The PD term (ω = 2π·`bandwidth_hz`, critically damped) only removes what the one-step-old neck accelerations leave.
Why this and not stiff position servos or a weld to a mocap target: measured in docs/model.md ("The shoulder
base"): a PD servo lags the path by (kv/kp)·v without feedforward, and a weld's damping acts on the velocity
relative to a mocap body, which MuJoCo keeps at zero, so it lags by ~2·timeconst·v.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from neckhead.biomech import names
from neckhead.biomech.model import ModelError, NeckModel


def _index(adr: np.ndarray) -> slice | np.ndarray:
    """A run of consecutive addresses as a slice (a view, cheaper to index with than an index array)."""
    if len(adr) and np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr))):
        return slice(int(adr[0]), int(adr[0]) + len(adr))
    return adr


class BaseDrive:
    """Computed-torque drive of a driven base on one MjModel copy (the loop's): `hold`, then `apply` every step."""

    def __init__(self, model: NeckModel, mj: mujoco.MjModel, dt_s: float, bandwidth_hz: float = 25.0) -> None:
        if not model.is_driven:
            raise ModelError(f"model {model.name!r} has a mocap base: use model.driven_base()")
        if not (math.isfinite(bandwidth_hz) and 0.0 < bandwidth_hz * dt_s <= 0.1):
            raise ValueError(f"bandwidth_hz·dt_s must be in (0, 0.1] for a stable drive, got {bandwidth_hz * dt_s}")
        self.mj = mj
        self.dofs = model.base_dofs
        self.qadr = np.array([int(mj.jnt_qposadr[j]) for j in model.base_joint_ids], dtype=np.int64)
        self.dt_s = float(dt_s)
        omega = 2.0 * math.pi * bandwidth_hz
        self.kp, self.kd = omega * omega, 2.0 * omega
        self._x = np.zeros(mj.nv)
        self._mx = np.zeros(mj.nv)
        self.q_index = _index(self.qadr)
        """`qadr` as a slice when consecutive (then `qpos[q_index]` is a view), else the index array."""
        self._v = _index(self.dofs)
        self._plan: list[tuple[list[float], list[float], list[float]]] = []
        sensor = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SENSOR, names.BASE_ACCELEROMETER)
        self.accel_adr = int(mj.sensor_adr[sensor]) if sensor >= 0 else -1
        self.gravity_m_s2 = float(np.linalg.norm(mj.opt.gravity)) or 1.0

    def hold(self, d: mujoco.MjData, pose: np.ndarray) -> None:
        """Place the base at `pose` (x, y, z m; pitch, roll rad) at rest, and the force that keeps it there.

        Call after the rest of qpos is set; runs `mj_forward` so that every derived quantity (the accelerometer
        included) belongs to the held state.
        """
        d.qpos[self.qadr] = pose
        d.qvel[self.dofs] = 0.0
        d.qfrc_applied[self.dofs] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_forward(self.mj, d)
        for _ in range(2):  # the neck's own accelerations enter the base's force; two passes settle them
            d.qacc[self.dofs] = 0.0
            self._set_force(d, np.zeros(len(self.dofs)))
            mujoco.mj_forward(self.mj, d)

    def apply(self, d: mujoco.MjData, prev: np.ndarray, now: np.ndarray, nxt: np.ndarray) -> None:
        """The base force for this step (after `mj_step1`): path poses one step before, at and after now (the
        loop plans a tick's steps at once instead: `plan`, then `apply_planned` each step, the same floats)."""
        dt = self.dt_s
        q, v = d.qpos[self.q_index], d.qvel[self._v]
        acc = (nxt - 2.0 * now + prev) / (dt * dt) + self.kp * (now - q) + self.kd * ((now - prev) / dt - v)
        self._set_force(d, acc)

    def plan(self, poses: np.ndarray) -> None:
        """Precompute, for a run of steps at once, what `apply_planned` needs of the path: `poses` (n + 2, 5) are
        the path one step before the first step, at each of the n steps, and one after the last. The path's second
        difference (the feed-forward acceleration) and backward difference (the reference velocity), elementwise
        the same arithmetic as per step."""
        dt = self.dt_s
        prev, now, nxt = poses[:-2], poses[1:-1], poses[2:]
        ff = (nxt - 2.0 * now + prev) / (dt * dt)
        vref = (now - prev) / dt
        self._plan = list(zip(ff.tolist(), np.asarray(now, dtype=np.float64).tolist(), vref.tolist(), strict=True))

    def apply_planned(self, d: mujoco.MjData, k: int) -> None:
        """The base force for step k of the last `plan` (after that step's `mj_step1`).

        q̈* = a_ff + kp (p − q) + kd (v_ref − q̇) on plain floats (five of them: numpy's per-call cost, not its
        arithmetic, is what vectors this small pay), the same operations in the same order as `apply`."""
        ff, now, vref = self._plan[k]
        kp, kd = self.kp, self.kd
        q, v = d.qpos[self.q_index].tolist(), d.qvel[self._v].tolist()
        self._set_force(d, [f + kp * (p - a) + kd * (r - b) for f, p, a, r, b in zip(ff, now, q, vref, v, strict=True)])

    def _set_force(self, d: mujoco.MjData, acc: np.ndarray | list[float]) -> None:
        x, mx, v = self._x, self._mx, self._v
        x[:] = d.qacc  # the neck's accelerations of the last step: the coupling through M
        x[v] = acc
        mujoco.mj_mulM(self.mj, d, mx, x)
        out = d.qfrc_applied
        if isinstance(v, slice):
            np.subtract(np.add(mx[v], d.qfrc_bias[v], out=out[v]), d.qfrc_passive[v], out=out[v])
        else:
            out[v] = mx[v] + d.qfrc_bias[v] - d.qfrc_passive[v]

    def pose(self, d: mujoco.MjData) -> np.ndarray:
        """The base's joint coordinates now: x, y, z (m), pitch, roll (rad)."""
        return np.array(d.qpos[self.qadr])

    def specific_force_base(self, d: mujoco.MjData) -> np.ndarray:
        """The accelerometer: acceleration minus gravity at the base's pivot, in its anatomical frame (m/s²)."""
        if self.accel_adr < 0:
            raise ModelError("the model has no base accelerometer")
        return np.array(d.sensordata[self.accel_adr : self.accel_adr + 3])
