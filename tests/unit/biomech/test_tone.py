"""Muscle tone in the static optimization: the balance holds at every tone, tone 0 is today's answer, tone adds
co-contraction (the projection of τā·1 onto the feasible set), and a bad tone is refused."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import Solver, StaticOptimizer, StaticsSettings
from neckhead.biomech.tone import TONE_ACTIVATION, ToneError, check_tone, null_space_cocontraction

POSES_DEG = ((0.0, 0.0, 0.0, 0.0), (30.0, -20.0, 10.0, -15.0), (-45.0, 40.0, -20.0, 20.0), (50.0, 50.0, 0.0, 0.0))
TONES = (0.0, 0.5, 1.0)
SOLVER_TOL_NM = 1e-9
"""DAQP's primal tolerance; the measured residuals are ≤ 1e-13 N·m."""


def _rad(pose: tuple[float, ...]) -> tuple[float, float, float, float]:
    yaw, pitch, shoulder_pitch, shoulder_roll = (math.radians(v) for v in pose)
    return yaw, pitch, shoulder_pitch, shoulder_roll


def _engine_residual_nm(model: NeckModel, qpos: np.ndarray, tilt: tuple[float, ...], act: np.ndarray) -> float:
    """Independent of the QP's E and r: MuJoCo's own generalized forces at rest with these activations."""
    m = model.mj
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    model.set_shoulder_tilt(d, *tilt)
    d.act[m.actuator_actadr[model.muscle_ids]] = act
    d.ctrl[model.muscle_ids] = act
    mujoco.mj_forward(m, d)
    dofs = model.neck_dofs
    net = d.qfrc_actuator[dofs] + d.qfrc_passive[dofs] - d.qfrc_bias[dofs]
    return float(np.max(np.abs(model.coupling_matrix(qpos).T @ net)))


@pytest.mark.parametrize("pose", POSES_DEG)
def test_tone_zero_reproduces_todays_activations_bit_for_bit(neck72: NeckModel, pose: tuple[float, ...]) -> None:
    today = StaticOptimizer(neck72).solve_pose(*_rad(pose))
    toned = StaticOptimizer(neck72).solve_pose(*_rad(pose), tone=0.0)
    assert np.array_equal(today.activations, toned.activations)
    assert today.residual_nm == toned.residual_nm


@pytest.mark.parametrize("pose", POSES_DEG)
def test_the_joint_torque_balance_holds_at_every_tone_as_at_tone_zero(
    neck72: NeckModel, pose: tuple[float, ...]
) -> None:
    opt = StaticOptimizer(neck72)
    head, tilt = _rad(pose)[:2], _rad(pose)[2:]
    results = {tone: opt.solve_pose(*head, *tilt, tone=tone) for tone in TONES}
    qpos = results[0.0].qpos
    engine = {tone: _engine_residual_nm(neck72, qpos, tilt, r.activations) for tone, r in results.items()}
    for tone, result in results.items():
        assert result.feasible
        assert result.residual_nm <= SOLVER_TOL_NM
        assert abs(result.residual_nm - results[0.0].residual_nm) <= SOLVER_TOL_NM
        assert abs(engine[tone] - engine[0.0]) <= 1e-7  # MuJoCo agrees: the same balance, tone or not


def test_tone_raises_the_mean_activation_monotonically(neck72: NeckModel) -> None:
    opt = StaticOptimizer(neck72)
    means = [opt.solve_pose(0.0, 0.0, tone=tone).activations.mean() for tone in TONES]
    assert means[0] < means[1] < means[2]
    assert means[2] > 0.5 * TONE_ACTIVATION  # tone 1 is a tense neck, not a rounding change


@pytest.mark.parametrize("pose", POSES_DEG[:2])
def test_the_toned_optimum_is_the_projection_of_the_uniform_background_onto_the_feasible_set(
    neck72: NeckModel, pose: tuple[float, ...]
) -> None:
    """KKT of min ½||a − τā1||² s.t. E a = r, 0 ≤ a ≤ 1: on the free muscles, a − τā1 lies in E's row space; on
    a muscle at its lower (upper) bound the multiplier pushes up (down)."""
    opt = StaticOptimizer(neck72)
    qpos = opt.pose_qpos(*_rad(pose)[:2])
    prob = opt.problem(qpos, *_rad(pose)[2:])
    act = opt.solve_problem(prob, 1.0)[0]
    grad = act - TONE_ACTIVATION
    free = (act > 1e-7) & (act < 1.0 - 1e-7)
    lam, *_ = np.linalg.lstsq(prob.E[:, free].T, grad[free], rcond=None)
    assert np.max(np.abs(prob.E[:, free].T @ lam - grad[free])) < 1e-6
    nu = grad - prob.E.T @ lam  # = ν_lower − ν_upper
    assert np.all(nu[act <= 1e-7] >= -1e-6)
    assert np.all(nu[act >= 1.0 - 1e-7] <= 1e-6)


def test_without_bounds_tone_adds_exactly_the_null_space_part_of_the_uniform_background(neck72: NeckModel) -> None:
    """The closed form a(τ) = E⁺r + τā·P·1 of the module docstring, on a load whose answer stays inside (0, 1)."""
    opt = StaticOptimizer(neck72)
    prob = opt.problem(opt.pose_qpos(0.0, 0.0))
    prob.r = prob.E @ np.full(prob.E.shape[1], 0.4)  # the torques of a uniform 0.4: a(0) = E⁺r, a(0.5) near 0.3-0.4
    closed = np.linalg.pinv(prob.E) @ prob.r + null_space_cocontraction(prob.E, 0.5)
    assert np.all((closed > 0.01) & (closed < 0.99))  # no bound active, so the closed form is the optimum
    act = opt.solve_problem(prob, 0.5)[0]
    assert np.max(np.abs(act - closed)) < 1e-8
    assert np.max(np.abs(prob.E @ (act - opt.solve_problem(prob, 0.0)[0]))) < SOLVER_TOL_NM  # the added part: no torque


@pytest.mark.parametrize("solver", ["osqp", "quadprog"])
def test_every_solver_finds_the_same_toned_optimum(neck72: NeckModel, solver: Solver) -> None:
    ref = StaticOptimizer(neck72).solve_pose(*_rad(POSES_DEG[1]), tone=1.0)
    other = StaticOptimizer(neck72, StaticsSettings(solver=solver)).solve_pose(*_rad(POSES_DEG[1]), tone=1.0)
    assert np.max(np.abs(ref.activations - other.activations)) < 1e-6


@pytest.mark.parametrize("bad", [-0.01, 1.01, math.nan, math.inf, True, "0.5", None])
def test_a_tone_outside_zero_to_one_is_refused(neck72: NeckModel, bad: object) -> None:
    with pytest.raises(ToneError, match="tone"):
        check_tone(bad)  # type: ignore[arg-type]
    with pytest.raises(ToneError):
        StaticOptimizer(neck72).solve_pose(0.0, 0.0, tone=bad)  # type: ignore[arg-type]


SWEEP_TILTS_RAD = np.radians([[0.0, 0.0], [10.0, -15.0], [-20.0, 20.0], [25.0, 5.0]])


def test_the_tilt_sweep_at_tone_zero_is_todays_sweep_bit_for_bit(neck72: NeckModel) -> None:
    today = StaticOptimizer(neck72).solve_tilt_sweep(0.3, -0.2, SWEEP_TILTS_RAD)
    toned = StaticOptimizer(neck72).solve_tilt_sweep(0.3, -0.2, SWEEP_TILTS_RAD, tone=0.0)
    assert np.array_equal(today.activations, toned.activations)
    assert np.array_equal(today.residual_nm, toned.residual_nm)


@pytest.mark.parametrize("tone", [0.5, 1.0])
def test_the_toned_tilt_sweep_agrees_with_solving_each_pose_alone(neck72: NeckModel, tone: float) -> None:
    sweep = StaticOptimizer(neck72).solve_tilt_sweep(0.3, -0.2, SWEEP_TILTS_RAD, tone=tone)
    opt = StaticOptimizer(neck72)
    for row, (pitch, roll) in zip(sweep.activations, SWEEP_TILTS_RAD, strict=True):
        alone = opt.solve_pose(0.3, -0.2, float(pitch), float(roll), tone=tone)
        assert np.max(np.abs(row - alone.activations)) < 1e-8
    assert np.all(sweep.feasible) and np.max(sweep.residual_nm) <= SOLVER_TOL_NM
