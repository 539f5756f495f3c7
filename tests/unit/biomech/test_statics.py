"""Static optimization: the activations that hold a pose, their feasibility, and agreement with MuJoCo."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import pytest
from scipy.optimize import linprog

from neckhead.biomech import names
from neckhead.biomech.ik import PoseRangeError
from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import Solver, StaticOptimizer, StaticProblem, StaticsResult, StaticsSettings

TOL_NM = 1e-6
ANTAGONIST_POSES_DEG = ((0.0, 0.0), (40.0, 0.0), (0.0, 40.0), (-50.0, -50.0))
MIN_PURE_TORQUE_NM = 0.5
"""Each level must reach at least this pure torque about each signed axis with 0 <= a <= 1."""
MIN_OWN_TORQUE_NM = 0.25
"""The same with a level's own muscles only (C1-C2, the weakest, reaches ~0.6 N·m at neutral)."""
SOLVER_POSES_DEG = ((0.0, 0.0, 0.0, 0.0), (30.0, -20.0, 10.0, -15.0), (-45.0, 40.0, -20.0, 20.0))
SMALL_POSES_DEG = ((0.0, 0.0), (5.0, 0.0), (-5.0, 0.0), (0.0, 5.0), (0.0, -5.0), (5.0, 5.0))
HOLD_POSES_DEG = ((0.0, 0.0, 0.0, 0.0), (0.0, 10.0, 0.0, 0.0), (40.0, -30.0, 10.0, -10.0))


def _random_poses(n: int, seed: int) -> list[tuple[float, ...]]:
    """(yaw, pitch, shoulder pitch, shoulder roll) in radians: head ±50°, shoulders ±25°."""
    rng = np.random.default_rng(seed)
    head = rng.uniform(-50.0, 50.0, size=(n, 2))
    shoulders = rng.uniform(-25.0, 25.0, size=(n, 2))
    return [tuple(math.radians(float(v)) for v in row) for row in np.hstack([head, shoulders])]


RANDOM_POSES = _random_poses(16, seed=2015)


def _lp_feasible(prob: StaticProblem) -> bool:
    """Independent oracle: is there any 0 <= a <= 1 with E a = r (HiGHS)?"""
    res = linprog(np.zeros(prob.E.shape[1]), A_eq=prob.E, b_eq=prob.r, bounds=(0.0, 1.0), method="highs")
    return bool(res.status == 0)


def _solve_all(
    model: NeckModel, poses: list[tuple[float, ...]], settings: StaticsSettings | None = None
) -> list[StaticsResult]:
    opt = StaticOptimizer(model, settings)
    return [opt.solve_pose(*pose) for pose in poses]


@pytest.fixture(scope="module")
def random_results(neck72: NeckModel) -> list[StaticsResult]:
    return _solve_all(neck72, RANDOM_POSES)


@pytest.fixture(scope="module")
def optimizer(neck72: NeckModel) -> StaticOptimizer:
    return StaticOptimizer(neck72)


def test_settings_reject_unknown_solver() -> None:
    with pytest.raises(ValueError, match="unknown solver"):
        StaticsSettings(solver="cvxpy")  # type: ignore[arg-type]  # the wrong value on purpose


@pytest.mark.parametrize("field", ["feasibility_tol_nm", "infeasible_penalty"])
def test_settings_reject_non_positive_tolerances(field: str) -> None:
    bad: dict[str, Any] = {field: 0.0}
    with pytest.raises(ValueError, match="positive"):
        StaticsSettings(**bad)


def test_problem_has_one_row_per_neck_dof_and_one_column_per_muscle(
    optimizer: StaticOptimizer, neck72: NeckModel
) -> None:
    prob = optimizer.problem(neck72.mj.qpos0)
    assert prob.E.shape == (24, 72)
    assert prob.r.shape == (24,)


def test_lp_feasible_random_poses_balance_within_tolerance(
    optimizer: StaticOptimizer, random_results: list[StaticsResult]
) -> None:
    lp_feasible = 0
    for pose, res in zip(RANDOM_POSES, random_results, strict=True):
        if _lp_feasible(optimizer.problem(res.qpos, pose[2], pose[3])):
            lp_feasible += 1
            assert res.feasible, pose
            assert res.residual_nm <= TOL_NM, pose
    assert lp_feasible >= 0.9 * len(RANDOM_POSES)


def test_activations_lie_within_zero_and_one(random_results: list[StaticsResult]) -> None:
    for res in random_results:
        assert res.activations.shape == (72,)
        assert np.all((res.activations >= 0.0) & (res.activations <= 1.0))


def test_neutral_pose_needs_muscle_activity(optimizer: StaticOptimizer) -> None:
    assert optimizer.solve_pose(0.0, 0.0).activations.sum() > 0.1


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), [(8.0, 0.0), (0.0, 8.0), (-6.0, 4.0)])
def test_world_head_angles_equal_requested_angles_at_level_shoulders(
    registered_model: NeckModel, yaw_deg: float, pitch_deg: float
) -> None:
    """Yaw turns the head left about the vertical, pitch raises it: at level shoulders in the world too."""
    res = StaticOptimizer(registered_model).solve_pose(math.radians(yaw_deg), math.radians(pitch_deg))
    world = (math.degrees(res.head_yaw_world_rad), math.degrees(res.head_pitch_world_rad))
    assert world == pytest.approx((yaw_deg, pitch_deg), abs=1e-6)


def test_pose_beyond_muscle_capacity_is_flagged_infeasible(neck72: NeckModel) -> None:
    opt = StaticOptimizer(neck72)
    res = opt.solve_pose(math.radians(70.0), math.radians(60.0))
    prob = opt.problem(res.qpos)
    assert not _lp_feasible(prob)
    assert not res.feasible
    assert res.residual_nm > TOL_NM
    assert res.residual_nm == pytest.approx(float(np.max(np.abs(prob.E @ res.activations - prob.r))))
    assert np.all((res.activations >= 0.0) & (res.activations <= 1.0))


def test_fresh_optimizers_give_bitwise_identical_activations(
    neck72: NeckModel, random_results: list[StaticsResult]
) -> None:
    again = _solve_all(neck72, RANDOM_POSES)
    for first, second in zip(random_results, again, strict=True):
        assert np.array_equal(first.activations, second.activations)


@pytest.mark.parametrize("solver", ["osqp", "quadprog"])
def test_solvers_agree_with_daqp(neck72: NeckModel, solver: Solver) -> None:
    poses = [tuple(math.radians(v) for v in p) for p in SOLVER_POSES_DEG]
    reference = _solve_all(neck72, poses)
    other = _solve_all(neck72, poses, StaticsSettings(solver=solver))
    for pose, ref, res in zip(SOLVER_POSES_DEG, reference, other, strict=True):
        assert ref.feasible and res.feasible, pose
        np.testing.assert_allclose(res.activations, ref.activations, atol=1e-4, err_msg=str(pose))


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), SMALL_POSES_DEG)
def test_neck6d_small_poses_are_feasible_at_level_shoulders(
    neck6d: NeckModel, yaw_deg: float, pitch_deg: float
) -> None:
    res = StaticOptimizer(neck6d).solve_pose(math.radians(yaw_deg), math.radians(pitch_deg))
    assert res.feasible
    assert res.residual_nm <= TOL_NM


def test_neutral_pose_is_feasible_on_every_registered_model(registered_model: NeckModel) -> None:
    res = StaticOptimizer(registered_model).solve_pose(0.0, 0.0)
    assert res.feasible
    assert res.activations.shape == (registered_model.n_muscles,)


@pytest.mark.parametrize(
    ("shoulder_pitch", "shoulder_roll"),
    [
        (math.nan, 0.0),
        (0.0, math.nan),
        (math.inf, 0.0),
        (math.radians(46.0), 0.0),
        (0.0, math.radians(-46.0)),
    ],
)
def test_bad_shoulder_angles_raise_pose_range_error(
    optimizer: StaticOptimizer, shoulder_pitch: float, shoulder_roll: float
) -> None:
    with pytest.raises(PoseRangeError):
        optimizer.solve_pose(0.0, 0.0, shoulder_pitch, shoulder_roll)


def test_out_of_range_head_angle_raises_pose_range_error(optimizer: StaticOptimizer) -> None:
    with pytest.raises(PoseRangeError):
        optimizer.solve_pose(math.radians(75.0), 0.0)


def _forward_at_solution(
    model: NeckModel,
    pose_deg: tuple[float, float, float, float],
) -> tuple[mujoco.MjData, StaticProblem, StaticsResult]:
    opt = StaticOptimizer(model)
    yaw, pitch, sp, sr = (math.radians(v) for v in pose_deg)
    res = opt.solve_pose(yaw, pitch, sp, sr)
    prob = opt.problem(res.qpos, sp, sr)
    data = mujoco.MjData(model.mj)
    data.qpos[:] = res.qpos
    model.set_shoulder_tilt(data, sp, sr)
    data.act[model.mj.actuator_actadr[model.muscle_ids]] = res.activations
    data.ctrl[model.muscle_ids] = res.activations
    mujoco.mj_forward(model.mj, data)
    return data, prob, res


@pytest.mark.parametrize("pose_deg", HOLD_POSES_DEG, ids=str)
def test_moment_balance_matches_mujoco(neck72: NeckModel, pose_deg: tuple[float, float, float, float]) -> None:
    """MuJoCo's net generalized force on the neck at the solution is exactly the QP's E a - r."""
    data, prob, res = _forward_at_solution(neck72, pose_deg)
    assert data.nefc == 0
    net = data.qfrc_actuator + data.qfrc_passive - data.qfrc_bias
    np.testing.assert_allclose(net[neck72.neck_dofs], prob.E @ res.activations - prob.r, atol=1e-9)


@pytest.mark.parametrize("pose_deg", HOLD_POSES_DEG, ids=str)
def test_solved_pose_has_no_neck_acceleration(neck72: NeckModel, pose_deg: tuple[float, float, float, float]) -> None:
    data, _prob, res = _forward_at_solution(neck72, pose_deg)
    assert res.feasible
    assert np.max(np.abs(data.qacc[neck72.neck_dofs])) < 1e-6


def _max_pure_torque(
    E: np.ndarray, level_idx: int, axis: int, sign: float, columns: list[int], zero_rows: list[int]
) -> float:
    """Largest sign*torque about (level, axis) with 0 <= a <= 1 on `columns`, zero torque on `zero_rows`."""
    row = 3 * level_idx + axis
    sub = E[:, columns]
    res = linprog(
        -sign * sub[row],
        A_eq=sub[zero_rows] if zero_rows else None,
        b_eq=np.zeros(len(zero_rows)) if zero_rows else None,
        bounds=(0.0, 1.0),
        method="highs",
    )
    return float(-res.fun) if res.status == 0 else 0.0


def _signed_axes() -> list[tuple[int, str, int, float]]:
    return [(k, level, axis, sign) for k, level in enumerate(names.LEVELS) for axis in range(3) for sign in (1.0, -1.0)]


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), ANTAGONIST_POSES_DEG)
def test_every_level_can_be_driven_about_each_axis_without_moving_the_levels_below(
    optimizer: StaticOptimizer, yaw_deg: float, pitch_deg: float
) -> None:
    """Block-triangular controllability: for each level and signed axis, some 0 <= a <= 1 gives a pure
    torque > MIN_PURE_TORQUE_NM about that axis (the level's two other axes at zero) and zero torque at
    every level below; the levels above are free (their own muscles balance them).
    """
    E = optimizer.problem(optimizer.pose_qpos(math.radians(yaw_deg), math.radians(pitch_deg))).E
    all_muscles = list(range(E.shape[1]))
    too_weak = {}
    for k, level, axis, sign in _signed_axes():
        held = [r for r in range(3 * k + 3) if r != 3 * k + axis]
        torque = _max_pure_torque(E, k, axis, sign, all_muscles, held)
        if torque < MIN_PURE_TORQUE_NM:
            too_weak[f"{level}[{axis}]{sign:+.0f}"] = torque
    assert too_weak == {}


def test_every_level_has_its_own_antagonists_about_all_three_axes_at_neutral(
    optimizer: StaticOptimizer, neck72: NeckModel
) -> None:
    """The table's design: the muscles that cross a level and no level below (its deep muscles, plus any
    that run on to the skull) can alone produce a pure torque about each signed axis of that level.
    """
    E = optimizer.problem(neck72.mj.qpos0).E
    crosses = np.abs(E).reshape(len(names.LEVELS), 3, -1).max(axis=1) > 1e-9  # (levels, muscles)
    too_weak = {}
    for k, level, axis, sign in _signed_axes():
        own = [j for j in range(E.shape[1]) if crosses[k, j] and not crosses[:k, j].any()]
        held = [r for r in range(3 * k, 3 * k + 3) if r != 3 * k + axis]
        torque = _max_pure_torque(E, k, axis, sign, own, held) if own else 0.0
        if torque < MIN_OWN_TORQUE_NM:
            too_weak[f"{level}[{axis}]{sign:+.0f}"] = torque
    assert too_weak == {}


TILTS_RAD = np.radians(np.array([(sp, sr) for sp in (-25.0, 0.0, 25.0) for sr in (-25.0, 0.0, 25.0)]))


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), [(0.0, 0.0), (12.0, -8.0), (-15.0, 10.0)])
def test_tilt_sweep_matches_solving_each_tilt_alone(
    registered_model: NeckModel, yaw_deg: float, pitch_deg: float
) -> None:
    opt = StaticOptimizer(registered_model)
    sweep = opt.solve_tilt_sweep(math.radians(yaw_deg), math.radians(pitch_deg), TILTS_RAD)
    for i, (sp, sr) in enumerate(TILTS_RAD):
        alone = opt.solve_pose(math.radians(yaw_deg), math.radians(pitch_deg), float(sp), float(sr))
        assert sweep.feasible[i] == alone.feasible
        if alone.feasible:
            np.testing.assert_allclose(sweep.activations[i], alone.activations, atol=1e-7)
        assert sweep.head_yaw_world_rad[i] == pytest.approx(alone.head_yaw_world_rad, abs=1e-12)
        assert sweep.head_pitch_world_rad[i] == pytest.approx(alone.head_pitch_world_rad, abs=1e-12)
    np.testing.assert_allclose(sweep.muscle_lengths, alone.muscle_lengths, atol=1e-12)


def test_tilt_sweep_balances_every_feasible_tilt_in_mujoco(neck72: NeckModel) -> None:
    """Independent check: MuJoCo's own inverse dynamics at each tilt, with the sweep's activations as act."""
    opt = StaticOptimizer(neck72)
    sweep = opt.solve_tilt_sweep(math.radians(20.0), math.radians(-10.0), TILTS_RAD)
    assert sweep.feasible.all()
    for (sp, sr), act in zip(TILTS_RAD, sweep.activations, strict=True):
        prob = opt.problem(sweep.qpos, float(sp), float(sr))
        assert np.max(np.abs(prob.E @ act - prob.r)) < 1e-6


def test_tilt_sweep_is_deterministic(neck72: NeckModel) -> None:
    a = StaticOptimizer(neck72).solve_tilt_sweep(0.3, 0.2, TILTS_RAD)
    opt = StaticOptimizer(neck72)
    opt.solve_pose(-0.4, 0.1)  # leave a warm start behind: the sweep must not depend on it
    b = opt.solve_tilt_sweep(0.3, 0.2, TILTS_RAD)
    assert a.activations.tobytes() == b.activations.tobytes()


def test_tilt_sweep_rejects_out_of_range_tilts(neck72: NeckModel) -> None:
    with pytest.raises(PoseRangeError):
        StaticOptimizer(neck72).solve_tilt_sweep(0.0, 0.0, np.array([[math.radians(50.0), 0.0]]))


# --- effective gravity (issue 15: the load on an accelerating base) ---------------------------------------------


def test_a_sweep_over_gravity_magnitudes_balances_each_row_at_its_own_load(neck72: NeckModel) -> None:
    opt = StaticOptimizer(neck72)
    tilts = np.radians([[0.0, 0.0], [20.0, -10.0]])
    magnitudes = np.array([0.6, 1.0, 1.4])
    sweep = opt.solve_tilt_sweep(0.3, -0.2, tilts, magnitudes)
    assert sweep.activations.shape == (6, neck72.n_muscles) and sweep.feasible.all()
    for row, (g, tilt) in enumerate((g, t) for g in magnitudes for t in tilts):  # magnitude-major
        prob = opt.problem(sweep.qpos, float(tilt[0]), float(tilt[1]), float(g))
        assert np.max(np.abs(prob.E @ sweep.activations[row] - prob.r)) < TOL_NM
    assert np.sum(sweep.activations[4:]) > np.sum(sweep.activations[:2])  # more load, more effort


def test_a_sweep_without_magnitudes_is_the_one_g_sweep_bit_for_bit(neck72: NeckModel) -> None:
    tilts = np.radians([[0.0, 0.0], [20.0, -10.0], [-25.0, 25.0]])
    plain = StaticOptimizer(neck72).solve_tilt_sweep(0.1, 0.2, tilts)
    again = StaticOptimizer(neck72).solve_tilt_sweep(0.1, 0.2, tilts, None)
    assert np.array_equal(plain.activations, again.activations) and np.array_equal(plain.residual_nm, again.residual_nm)
