"""Static optimization: the muscle activations that hold a pose against gravity (the paper's inverse dynamics).

At a pose with zero velocity and acceleration the muscles must supply tau = qfrc_bias - qfrc_passive on the
neck's degrees of freedom. Muscle force is affine in activation, f = g*a + b, with g and b taken from MuJoCo
itself (`mj_fwdActuation` at activation 0 and 1), so the statics cannot drift from the engine's curves.
The moment matrix maps forces to joint torques. With coupled joints the balance is projected onto the
chain's independent coordinates (the null space of the coupling constraints), which removes the unknown
constraint forces exactly. Then

    min ||a||^2   s.t.   E a = r,   0 <= a <= 1

is solved with DAQP, a dense dual active-set QP solver, warm-started from the previous solution's active set.
An infeasible pose gets the penalized least-squares solution min ||a||^2 + w ||E a - r||^2 and is flagged with
its residual.

Data generation visits every head pose at many shoulder tilts. Relative to the base the pose is the same, so the
IK, the muscle lengths, gains, moment arms and E do not change with the tilt; only gravity turns in the base
frame, and the gravity torque is linear in it. `solve_tilt_sweep` therefore builds E once per head pose, keeps one
DAQP workspace (only the right-hand side changes, the working set carries over) and is about 6x faster per
sample than `solve_pose`, with the same answer to ~1e-13.

Muscle tone τ ∈ [0, 1] (`neckhead.biomech.tone`) changes only the cost: min ||a − τ·ā·1||², i.e. the linear term
f = −τā·1 next to the same identity Hessian, so the moment balance stays an equality constraint (it holds at
every τ as at τ = 0) and τ = 0 is today's QP, bit-identical. See that module for the derivation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import daqp
import mujoco
import numpy as np

from neckhead.biomech.frames import base_rotations, direction_angles, directions_angles
from neckhead.biomech.ik import NumericIK, PoseRangeError
from neckhead.biomech.model import NeckModel
from neckhead.biomech.split_ik import SplitIK
from neckhead.biomech.tone import tone_linear_term

Solver = Literal["daqp", "osqp", "quadprog"]


@dataclass(frozen=True)
class StaticsSettings:
    """Solver settings; saved with every dataset."""

    solver: Solver = "daqp"
    feasibility_tol_nm: float = 1e-6
    """A pose is feasible when the moment balance holds to this (max abs, N·m)."""
    infeasible_penalty: float = 1e6
    """Weight w of the moment residual in the penalized least-squares fallback."""
    warm_start: bool = True
    passive_fibre_force: bool = True
    """Count the muscles' passive fibre force (their force at activation 0). False drops it, as OpenSim's Static
    Optimization does (the `bench statics --vs-opensim` equal-assumptions mode)."""
    min_activation: float = 0.0
    """Lower bound of every activation; OpenSim's SO uses its muscles' minimum control (0.01 for Millard muscles).
    The cost is min sum(a^2) either way, which is OpenSim's default (activation exponent 2)."""

    def __post_init__(self) -> None:
        if self.solver not in ("daqp", "osqp", "quadprog"):
            raise ValueError(f"unknown solver {self.solver!r}; choose daqp, osqp or quadprog")
        if not self.feasibility_tol_nm > 0 or not self.infeasible_penalty > 0:
            raise ValueError("feasibility_tol_nm and infeasible_penalty must be positive")
        if not 0.0 <= self.min_activation < 1.0:
            raise ValueError(f"min_activation must be in [0, 1), got {self.min_activation}")

    def to_dict(self) -> dict[str, Any]:
        """The settings as saved with a dataset; the OpenSim-assumption fields only when they differ from their
        defaults, so the job identity of every default dataset stays what it was."""
        d = asdict(self)
        for name in _ASSUMPTION_FIELDS:
            if d[name] == _DEFAULTS[name]:
                del d[name]
        return d


_ASSUMPTION_FIELDS = ("passive_fibre_force", "min_activation")
_DEFAULTS: dict[str, Any] = {"passive_fibre_force": True, "min_activation": 0.0}


@dataclass
class StaticProblem:
    """The QP data of one pose: E a = r over the independent coordinates, plus what a sample records."""

    E: np.ndarray
    r: np.ndarray
    muscle_lengths: np.ndarray
    gain: np.ndarray
    bias: np.ndarray


@dataclass
class StaticsResult:
    activations: np.ndarray
    residual_nm: float
    feasible: bool
    muscle_lengths: np.ndarray
    qpos: np.ndarray
    head_yaw_world_rad: float = 0.0
    head_pitch_world_rad: float = 0.0
    iterations: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


class StaticOptimizer:
    """IK + statics for one model; holds an MjData, so use one instance per thread or process."""

    def __init__(self, model: NeckModel, settings: StaticsSettings | None = None) -> None:
        self.model = model
        self.settings = settings or StaticsSettings()
        m = model.mj
        self.data = mujoco.MjData(m)
        self.split_ik = SplitIK(model.anatomy) if model.anatomy is not None and model.has_ball_chain else None
        self.numeric_ik = None if self.split_ik is not None else NumericIK(model)
        self._moment = np.zeros((m.nu, m.nv))
        n = model.n_muscles
        self._lower = np.full(n, self.settings.min_activation)
        self._upper = np.ones(n)
        self._hessian = np.eye(n)
        self._last_x: np.ndarray | None = None
        self._chain_level_qadr = [int(m.jnt_qposadr[j]) for j in model.chain_joint_ids]

    # --- poses ---
    def pose_qpos(self, yaw_rad: float, pitch_rad: float) -> np.ndarray:
        """IK: qpos for a head orientation relative to the shoulder base."""
        if self.split_ik is not None:
            quats = self.split_ik.solve(yaw_rad, pitch_rad)
            qpos: np.ndarray = np.array(self.model.mj.qpos0, dtype=np.float64)
            for adr, quat in zip(self._chain_level_qadr, quats, strict=True):
                qpos[adr : adr + 4] = quat
            return qpos
        assert self.numeric_ik is not None
        return self.numeric_ik.solve(yaw_rad, pitch_rad)

    # --- statics ---
    def _place_at_rest(self, qpos: np.ndarray, shoulder_pitch_rad: float, shoulder_roll_rad: float) -> None:
        """The pose at rest on the tilted base, MuJoCo's positions computed: the first steps of `problem`."""
        d = self.data
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        self.model.set_shoulder_tilt(d, shoulder_pitch_rad, shoulder_roll_rad)
        mujoco.mj_fwdPosition(self.model.mj, d)

    def pose_lengths(
        self, qpos: np.ndarray, shoulder_pitch_rad: float = 0.0, shoulder_roll_rad: float = 0.0
    ) -> np.ndarray:
        """The pose's muscle lengths exactly as `problem` gives them (`StaticProblem.muscle_lengths`), without the
        rest of the balance (velocity and actuation stages, the moment matrix): what a controller that never asks
        for the static optimum needs of it each tick."""
        self._place_at_rest(qpos, shoulder_pitch_rad, shoulder_roll_rad)
        out: np.ndarray = self.data.actuator_length[self.model.muscle_ids].copy()
        return out

    def problem(
        self,
        qpos: np.ndarray,
        shoulder_pitch_rad: float = 0.0,
        shoulder_roll_rad: float = 0.0,
        gravity_scale: float = 1.0,
    ) -> StaticProblem:
        """Moment balance of a pose at rest: E (n_independent x n_muscles), r.

        `gravity_scale` multiplies the gravity load (the effective-gravity magnitude in g, `gravity_load`): at
        qvel = 0 the bias force is gravity alone, so the load under a base acceleration is the scaled bias.
        """
        m, d, model = self.model.mj, self.data, self.model
        self._place_at_rest(qpos, shoulder_pitch_rad, shoulder_roll_rad)
        mujoco.mj_fwdVelocity(m, d)
        ids = model.muscle_ids
        d.act[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_fwdActuation(m, d)
        bias = d.actuator_force[ids].copy()
        d.act[:] = 1.0
        d.ctrl[ids] = 1.0
        mujoco.mj_fwdActuation(m, d)
        gain = d.actuator_force[ids] - bias
        if not self.settings.passive_fibre_force:
            bias = np.zeros_like(bias)
        mujoco.mju_sparse2dense(self._moment, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
        moment = self._moment[np.ix_(ids, model.neck_dofs)]  # (n_muscles, n_neck_dofs)
        tau = gravity_scale * d.qfrc_bias[model.neck_dofs] - d.qfrc_passive[model.neck_dofs]
        coupling = model.coupling_matrix(qpos)
        E = coupling.T @ (moment.T * gain)
        r = coupling.T @ (tau - moment.T @ bias)
        return StaticProblem(E=E, r=r, muscle_lengths=d.actuator_length[ids].copy(), gain=gain, bias=bias)

    def solve_problem(self, prob: StaticProblem, tone: float = 0.0) -> tuple[np.ndarray, float, bool, int]:
        """Activations, residual (N·m, max abs), feasible, solver iterations; `tone` τ ∈ [0, 1] adds co-contraction
        in the null space of the balance (`neckhead.biomech.tone`)."""
        solver = self.settings.solver
        f = tone_linear_term(tone, prob.E.shape[1])
        if solver == "daqp":
            act, iters, ok = self._solve_daqp(prob, f)
        elif solver == "osqp":
            act, iters, ok = _solve_osqp(prob, f)
        else:
            act, iters, ok = _solve_quadprog(prob, f)
        residual = float(np.max(np.abs(prob.E @ act - prob.r))) if prob.r.size else 0.0
        if not ok or residual > self.settings.feasibility_tol_nm:
            act = self._solve_penalized(prob, f)
            residual = float(np.max(np.abs(prob.E @ act - prob.r)))
            self._last_x = None
            return act, residual, residual <= self.settings.feasibility_tol_nm, iters
        return act, residual, True, iters

    def _solve_daqp(self, prob: StaticProblem, f: np.ndarray) -> tuple[np.ndarray, int, bool]:
        n = prob.E.shape[1]
        n_eq = prob.E.shape[0]
        bupper = np.concatenate([self._upper, prob.r])
        blower = np.concatenate([self._lower, prob.r])
        sense = np.concatenate([np.zeros(n, dtype=np.int32), np.full(n_eq, 5, dtype=np.int32)])
        start = self._last_x if self.settings.warm_start else None
        x, _fval, exitflag, info = daqp.solve(
            self._hessian, f, np.ascontiguousarray(prob.E), bupper, blower, sense, primal_start=start, primal_tol=1e-9
        )
        ok = exitflag == 1
        x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
        self._last_x = x if ok else None
        return x, int(info.get("iterations", 0)), ok

    def _solve_penalized(self, prob: StaticProblem, tone_f: np.ndarray | None = None) -> np.ndarray:
        w = self.settings.infeasible_penalty
        n = prob.E.shape[1]
        H = self._hessian + w * prob.E.T @ prob.E
        f = -w * prob.E.T @ prob.r
        if tone_f is not None and np.any(tone_f):  # tone 0 leaves today's fallback untouched
            f = f + tone_f
        x, _fval, _exitflag, _info = daqp.solve(
            H, f, np.zeros((0, n)), self._upper.copy(), self._lower.copy(), np.zeros(n, dtype=np.int32), primal_tol=1e-9
        )
        return np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)

    def solve_pose(
        self,
        yaw_rad: float,
        pitch_rad: float,
        shoulder_pitch_rad: float = 0.0,
        shoulder_roll_rad: float = 0.0,
        tone: float = 0.0,
    ) -> StaticsResult:
        """IK + statics of one pose given relative to the shoulder base, at muscle tone `tone`."""
        for label, value in (("shoulder pitch", shoulder_pitch_rad), ("shoulder roll", shoulder_roll_rad)):
            if not math.isfinite(value):
                raise PoseRangeError(f"{label} must be finite, got {value}")
            if abs(value) > math.radians(45.0):
                raise PoseRangeError(f"{label} {math.degrees(value):.2f} deg is outside ±45 deg")
        qpos = self.pose_qpos(yaw_rad, pitch_rad)
        prob = self.problem(qpos, shoulder_pitch_rad, shoulder_roll_rad)
        act, residual, feasible, iters = self.solve_problem(prob, tone)
        fwd = self.data.xmat[self.model.head_body_id].reshape(3, 3) @ self.model.head_forward_local
        yaw_w, pitch_w = direction_angles(fwd)
        return StaticsResult(
            activations=act,
            residual_nm=residual,
            feasible=feasible,
            muscle_lengths=prob.muscle_lengths,
            qpos=qpos,
            head_yaw_world_rad=yaw_w,
            head_pitch_world_rad=pitch_w,
            iterations=iters,
        )

    def problem_under(self, qpos: np.ndarray, gravity_base: np.ndarray) -> StaticProblem:
        """Moment balance of a pose held on an accelerating base: `gravity_base` is the effective gravity g − a in
        the base frame, in g (the sensed specific force, negated; (0, 0, −1) on level shoulders at rest)."""
        pitch, roll, scale = gravity_load(gravity_base)
        return self.problem(qpos, pitch, roll, scale)

    def solve_tilt_sweep(
        self,
        yaw_rad: float,
        pitch_rad: float,
        tilts_rad: np.ndarray,
        gravity_g: np.ndarray | None = None,
        tone: float = 0.0,
    ) -> TiltSweep:
        """One head pose (relative to the base) at each (shoulder pitch, roll) row of `tilts_rad` (k, 2).

        With `gravity_g` (m,), every tilt at every effective-gravity magnitude (in g): k·m rows, magnitude-major
        (row = g_index·k + tilt_index); the load is linear in the gravity vector, so a magnitude costs one QP per
        tilt and nothing else. None is exactly the one magnitude 1 g (today's sweep, bit-identical).
        `tone` τ: every row at that muscle tone (`neckhead.biomech.tone`; 0 is today's sweep, bit-identical).
        Deterministic: every call starts from a cold QP workspace, so the result depends only on the arguments.
        Raises PoseRangeError when the IK cannot reach the head pose.
        """
        return _tilt_sweep(self, yaw_rad, pitch_rad, tilts_rad, gravity_g, tone)


def gravity_load(gravity_base: np.ndarray) -> tuple[float, float, float]:
    """(shoulder pitch, shoulder roll, magnitude in g) whose gravity load equals an effective gravity g − a given in
    the base frame in g: the tilt turns (0, 0, −1) into its direction (pitch = asin(x), roll = atan2(−y, −z) of
    the unit vector, `frames.base_rotation`ᵀ·(0, 0, −1) inverted) and the magnitude scales the load."""
    g = np.asarray(gravity_base, dtype=np.float64).reshape(3)
    scale = float(np.linalg.norm(g))
    if not (math.isfinite(scale) and scale > 1e-9):
        raise ValueError(f"effective gravity must be finite and non-zero, got {g.tolist()}")
    x, y, z = (float(v) / scale for v in g)
    return math.asin(max(-1.0, min(1.0, x))), math.atan2(-y, -z), scale


@dataclass
class TiltSweep:
    """One head pose (relative to the base) solved at k shoulder tilts."""

    qpos: np.ndarray
    muscle_lengths: np.ndarray
    activations: np.ndarray
    """(k, n_muscles)"""
    residual_nm: np.ndarray
    feasible: np.ndarray
    head_yaw_world_rad: np.ndarray
    head_pitch_world_rad: np.ndarray


def snake_order(tilts_rad: np.ndarray) -> np.ndarray:
    """Visit a (pitch, roll) grid row by row, reversing every other row, so each QP starts next to the last."""
    pitch_values = np.unique(tilts_rad[:, 0])
    row = np.searchsorted(pitch_values, tilts_rad[:, 0])
    roll_key = np.where(row % 2 == 0, tilts_rad[:, 1], -tilts_rad[:, 1])
    order: np.ndarray = np.lexsort((roll_key, row))
    return order


def _tilt_sweep(
    opt: StaticOptimizer,
    yaw_rad: float,
    pitch_rad: float,
    tilts_rad: np.ndarray,
    gravity_g: np.ndarray | None,
    tone: float = 0.0,
) -> TiltSweep:
    model, m, d = opt.model, opt.model.mj, opt.data
    tilts_rad = np.asarray(tilts_rad, dtype=np.float64).reshape(-1, 2)
    magnitudes = np.ones(1) if gravity_g is None else np.asarray(gravity_g, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(magnitudes)) or np.any(magnitudes <= 0.0):
        raise ValueError("effective-gravity magnitudes must be finite and positive")
    for label, values in (("shoulder pitch", tilts_rad[:, 0]), ("shoulder roll", tilts_rad[:, 1])):
        if not np.all(np.isfinite(values)) or np.any(np.abs(values) > math.radians(45.0)):
            raise PoseRangeError(f"{label} must be finite and within ±45 deg")
    qpos = opt.pose_qpos(yaw_rad, pitch_rad)
    level = opt.problem(qpos, 0.0, 0.0)
    fwd_level = d.xmat[model.head_body_id].reshape(3, 3) @ model.head_forward_local
    coupling = model.coupling_matrix(qpos)
    gravity = np.array(m.opt.gravity)
    gravity_basis = coupling.T @ _unit_gravity_forces(m, d)[model.neck_dofs]  # (n_independent, 3)
    rot = base_rotations(tilts_rad[:, 0], tilts_rad[:, 1])
    gravity_in_base = np.einsum("kji,j->ki", rot, gravity)  # R^T g per tilt
    if gravity_g is not None:  # magnitude-major: every tilt at each effective-gravity magnitude in turn
        gravity_in_base = (magnitudes[:, None, None] * gravity_in_base[None]).reshape(-1, 3)
        rot = np.tile(rot, (len(magnitudes), 1, 1))
    rhs = (level.r - gravity_basis @ gravity)[None, :] + gravity_in_base @ gravity_basis.T  # (k, n_independent)
    fwd = rot @ fwd_level
    head_yaw_world, head_pitch_world = directions_angles(fwd)
    E = np.ascontiguousarray(level.E)
    n, k = E.shape[1], len(rhs)
    out = TiltSweep(
        qpos=qpos,
        muscle_lengths=level.muscle_lengths,
        activations=np.zeros((k, n)),
        residual_nm=np.zeros(k),
        feasible=np.zeros(k, dtype=bool),
        head_yaw_world_rad=head_yaw_world,
        head_pitch_world_rad=head_pitch_world,
    )
    order = snake_order(tilts_rad)
    if gravity_g is not None:  # each magnitude's tilts in snake order, reversed every other one (neighbouring QPs)
        order = np.concatenate(
            [g * len(tilts_rad) + (order if g % 2 == 0 else order[::-1]) for g in range(len(magnitudes))]
        )
    _solve_tilts(opt, level, E, rhs, order, out, tone_linear_term(tone, E.shape[1]))
    out.feasible[:] = out.residual_nm <= opt.settings.feasibility_tol_nm
    return out


def _unit_gravity_forces(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(nv, 3): the gravity part of the generalized force for unit gravity along each world axis (qvel = 0).

    The model's own gravity is restored afterwards.
    """
    basis = np.zeros((m.nv, 3))
    column = np.zeros(m.nv)
    gravity = np.array(m.opt.gravity)
    try:
        for axis in range(3):
            m.opt.gravity[:] = np.eye(3)[axis]
            mujoco.mj_rne(m, d, 0, column)
            basis[:, axis] = column
    finally:
        m.opt.gravity[:] = gravity
    return basis


def _solve_tilts(
    opt: StaticOptimizer,
    level: StaticProblem,
    E: np.ndarray,
    rhs: np.ndarray,
    order: np.ndarray,
    out: TiltSweep,
    f: np.ndarray,
) -> None:
    """Solve the QP of each tilt (row of `rhs`) in `order` into `out`, warm-starting each from the last.

    An infeasible tilt gets the penalized answer and the next one starts from a fresh workspace.
    """
    n, n_eq = E.shape[1], E.shape[0]
    sense = np.concatenate([np.zeros(n, dtype=np.int32), np.full(n_eq, 5, dtype=np.int32)])
    upper = np.concatenate([opt._upper, np.zeros(n_eq)])
    lower = np.concatenate([opt._lower, np.zeros(n_eq)])
    tol = opt.settings.feasibility_tol_nm
    qp: daqp.Model | None = None
    for i in order:
        r = rhs[i]
        upper[n:] = r
        lower[n:] = r
        if qp is None:
            qp = daqp.Model()
            settings = qp.settings
            settings["primal_tol"] = 1e-9
            qp.settings = settings
            qp.setup(opt._hessian, f, E, upper, lower, sense)
        else:
            qp.update(bupper=upper, blower=lower)
        x, _fval, exitflag, _info = qp.solve()
        act = np.asarray(x, dtype=np.float64)
        np.maximum(act, 0.0, out=act)
        np.minimum(act, 1.0, out=act)
        residual = float(np.abs(E @ act - r).max()) if n_eq else 0.0
        if exitflag != 1 or not residual <= tol:
            act = opt._solve_penalized(
                StaticProblem(E=E, r=r, muscle_lengths=level.muscle_lengths, gain=level.gain, bias=level.bias), f
            )
            residual = float(np.abs(E @ act - r).max())
            qp = None  # the next tilt starts from a fresh workspace
        out.activations[i] = act
        out.residual_nm[i] = residual


def _solve_osqp(prob: StaticProblem, f: np.ndarray) -> tuple[np.ndarray, int, bool]:
    """General-purpose baseline (as in the MyoSuite static-optimization tutorial); tight tolerances."""
    import osqp
    from scipy import sparse

    n = prob.E.shape[1]
    A = sparse.vstack([sparse.csc_matrix(prob.E), sparse.eye(n)], format="csc")
    lo = np.concatenate([prob.r, np.zeros(n)])
    hi = np.concatenate([prob.r, np.ones(n)])
    solver = osqp.OSQP()
    solver.setup(
        P=sparse.eye(n, format="csc"),
        q=f,
        A=A,
        l=lo,
        u=hi,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        polishing=True,
        max_iter=20000,
    )
    res = solver.solve(raise_error=False)
    ok = res.info.status_val in (1, 2)
    x = np.zeros(n) if res.x is None else np.clip(np.asarray(res.x), 0.0, 1.0)
    return x, int(res.info.iter), ok


def _solve_quadprog(prob: StaticProblem, f: np.ndarray) -> tuple[np.ndarray, int, bool]:
    import quadprog

    n = prob.E.shape[1]
    C = np.hstack([prob.E.T, np.eye(n), -np.eye(n)])
    b = np.concatenate([prob.r, np.zeros(n), -np.ones(n)])
    try:
        x, _f, _xu, iters, _lag, _act = quadprog.solve_qp(np.eye(n), 0.0 - f, C, b, meq=prob.E.shape[0])
    except ValueError:
        return np.zeros(n), 0, False
    return np.clip(x, 0.0, 1.0), int(iters[0]), True
