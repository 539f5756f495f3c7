"""The stretch reflex: gains, control law, and holding a solved pose against a kick (1 s simulations)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.reflex import HoldResult, ReflexGains, StretchReflex, hold_pose, optimal_lengths
from neckhead.biomech.statics import StaticOptimizer, StaticsResult

HOLD_S = 1.0
KICK_RAD_S = 0.05
HELD_POSES_DEG = ((0.0, 0.0), (30.0, 20.0), (-40.0, -30.0))


def _kick(model: NeckModel) -> np.ndarray:
    """A small joint-velocity kick: KICK_RAD_S about every level's pitch and yaw axes."""
    kick = np.zeros(len(model.neck_dofs))
    kick[1::3] = KICK_RAD_S
    kick[2::3] = KICK_RAD_S
    return kick


@pytest.fixture(scope="module")
def solved(neck72: NeckModel) -> dict[tuple[float, float], StaticsResult]:
    opt = StaticOptimizer(neck72)
    poses = {p: opt.solve_pose(math.radians(p[0]), math.radians(p[1])) for p in HELD_POSES_DEG}
    assert all(res.feasible for res in poses.values())
    return poses


@pytest.fixture(scope="module")
def reflex_holds(
    neck72: NeckModel,
    solved: dict[tuple[float, float], StaticsResult],
) -> dict[tuple[float, float], HoldResult]:
    return {
        p: hold_pose(
            neck72, res.qpos, res.activations, duration_s=HOLD_S, kick_qvel=_kick(neck72), reflex=StretchReflex(neck72)
        )
        for p, res in solved.items()
    }


@pytest.mark.parametrize(("kp", "kd"), [(-1.0, 2.0), (50.0, -0.1), (math.nan, 2.0), (50.0, math.nan), (math.inf, 2.0)])
def test_gains_reject_negative_or_non_finite_values(kp: float, kd: float) -> None:
    with pytest.raises(ValueError, match="gains"):
        ReflexGains(kp=kp, kd=kd)


def test_optimal_lengths_are_positive(neck72: NeckModel) -> None:
    l0 = optimal_lengths(neck72)
    assert l0.shape == (neck72.n_muscles,)
    assert np.all(np.isfinite(l0) & (l0 > 0.0))


def _data_at(model: NeckModel, res: StaticsResult, qvel: np.ndarray | None = None) -> mujoco.MjData:
    data = mujoco.MjData(model.mj)
    data.qpos[:] = res.qpos
    if qvel is not None:
        data.qvel[model.neck_dofs] = qvel
    mujoco.mj_forward(model.mj, data)
    return data


def test_control_at_the_setpoint_at_rest_is_the_voluntary_activation(
    neck72: NeckModel, solved: dict[tuple[float, float], StaticsResult]
) -> None:
    res = solved[(30.0, 20.0)]
    data = _data_at(neck72, res)
    reflex = StretchReflex(neck72)
    reflex.set_target(res.activations, data.actuator_length[neck72.muscle_ids])
    np.testing.assert_allclose(reflex.control(data), res.activations, atol=1e-12)


def test_control_is_clipped_to_zero_and_one(
    neck72: NeckModel, solved: dict[tuple[float, float], StaticsResult]
) -> None:
    res = solved[(0.0, 0.0)]
    data = _data_at(neck72, res, qvel=10.0 * _kick(neck72))
    lengths = data.actuator_length[neck72.muscle_ids]
    scale = np.where(np.arange(neck72.n_muscles) % 2 == 0, 0.7, 1.3)  # far stretched / far shortened
    reflex = StretchReflex(neck72)
    reflex.set_target(np.full(neck72.n_muscles, 0.5), lengths * scale)
    u = reflex.control(data)
    assert np.all((u >= 0.0) & (u <= 1.0))
    assert np.all(u[0::2] == 1.0)
    assert np.all(u[1::2] == 0.0)


def test_apply_writes_the_control_into_the_muscle_ctrl(
    neck72: NeckModel, solved: dict[tuple[float, float], StaticsResult]
) -> None:
    res = solved[(-40.0, -30.0)]
    data = _data_at(neck72, res, qvel=_kick(neck72))
    reflex = StretchReflex(neck72)
    reflex.set_target(res.activations, data.actuator_length[neck72.muscle_ids] * 0.999)
    reflex.apply(data)
    np.testing.assert_array_equal(data.ctrl[neck72.muscle_ids], reflex.control(data))


@pytest.mark.parametrize("pose_deg", HELD_POSES_DEG, ids=str)
def test_reflex_holds_a_kicked_pose_within_one_degree(
    reflex_holds: dict[tuple[float, float], HoldResult], pose_deg: tuple[float, float]
) -> None:
    held = reflex_holds[pose_deg]
    assert not held.diverged
    assert held.final_drift_deg < 1.0


def test_open_loop_kicked_pose_drifts_more_than_with_the_reflex(
    neck72: NeckModel,
    solved: dict[tuple[float, float], StaticsResult],
    reflex_holds: dict[tuple[float, float], HoldResult],
) -> None:
    pose = (30.0, 20.0)
    res = solved[pose]
    open_loop = hold_pose(neck72, res.qpos, res.activations, duration_s=HOLD_S, kick_qvel=_kick(neck72), reflex=None)
    assert open_loop.final_drift_deg > 1.0
    assert open_loop.final_drift_deg > 10.0 * reflex_holds[pose].final_drift_deg
