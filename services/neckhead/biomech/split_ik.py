"""The anatomy-level IK: a head orientation split over the levels of an anatomy model; no compiled model needed.

Head orientation is (yaw, pitch) of the head's forward axis relative to the shoulder base, with no roll relative to
it (`neckhead.biomech.frames.head_quat`). The head's rotation vector is split over the 8 levels with published
per-level, per-axis fractions (a rotation-vector split, not Euler angles, which flip near 85°); the top joint
closes the chain exactly. The MJCF builder sweeps these poses to size the muscles' length ranges before any model
is compiled, so this module may depend on the anatomy table only (an import-linter contract keeps it so).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from neckhead.biomech.frames import head_quat
from neckhead.errors import NeckheadError

if TYPE_CHECKING:
    from neckhead.biomech.anatomy import Anatomy, Joint

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class PoseRangeError(NeckheadError, ValueError):
    """A requested pose lies outside the model's range of motion (or is not finite)."""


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
        raise PoseRangeError(
            f"pitch {pitch_deg:.3f} deg is outside the model's range [-{hr.pitch_down_deg:g}, {hr.pitch_up_deg:g}] deg"
        )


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
