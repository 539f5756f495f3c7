"""`neckhead bench base`: three ways to move the shoulder base along a wagon path, measured (docs/model.md).

* computed torque (what the loop uses, `neckhead.biomech.base_drive`): the base on slide/hinge joints, the force
  that gives them the path's acceleration through MuJoCo's mass matrix, plus a PD on the residual;
* stiff position servos on the same joints (MuJoCo `position` actuators, critically damped, no feedforward);
* a weld of a free-floating base to a mocap target that follows the path (soft constraint, `solref`).

Each runs the built-in model with the neck held by the stretch reflex at its neutral static optimum, over the base
paths of `wagon_bumps`, `wagon_braking` and `wagon_ride` (translation and tilt), at the loop's 1 ms step. Figures:
the largest position and angle error against the path at any step, whether the run stayed finite, and the cost
per physics step (median of 3 repeats, the drive's own work included).
"""

from __future__ import annotations

import copy
import functools
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from neckhead.bench.report import check, verdict
from neckhead.biomech import names
from neckhead.biomech.base_drive import BaseDrive
from neckhead.biomech.frames import base_quat
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.reflex import StretchReflex
from neckhead.biomech.statics import StaticOptimizer
from neckhead.simulation.scenario import load_scenario

DT_S = 0.001
SCENARIOS = ("wagon_bumps", "wagon_braking", "wagon_ride")
SERVO_HZ = (25.0, 100.0)
WELD_TIMECONST_S = (0.002, 0.005)
"""MuJoCo's recommended floor for a constraint's time constant is two time steps."""

Step = Callable[[int], None]


def _paths(name: str, duration_s: float) -> np.ndarray:
    """(n + 2, 5) the base's joint path one step before 0 to one step after duration_s."""
    s = load_scenario(name)
    t = np.arange(-1, round(duration_s / DT_S) + 2) * DT_S
    return np.column_stack([s.base_path_m(t), s.shoulders_path_rad(t)])


def _hold_neck(model: NeckModel, mj: mujoco.MjModel, d: mujoco.MjData) -> StretchReflex:
    """The neutral head pose (already in d.qpos) at its static optimum, held by the stretch reflex (kp 50, kd 2)."""
    opt = StaticOptimizer(model)
    act = opt.solve_problem(opt.problem(opt.pose_qpos(0.0, 0.0)))[0]
    d.act[mj.actuator_actadr[model.muscle_ids]] = act
    d.ctrl[model.muscle_ids] = act
    reflex = StretchReflex(model)
    mujoco.mj_forward(mj, d)
    reflex.set_target(act, d.actuator_length[model.muscle_ids])
    return reflex


def _computed_torque(path: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData, Step, Callable[[], np.ndarray]]:
    model = builtin_model().driven_base()
    mj = copy.deepcopy(model.mj)
    mj.opt.timestep = DT_S
    d = mujoco.MjData(mj)
    _place_neck(model, mj, d)
    drive = BaseDrive(model, mj, DT_S)
    reflex = _hold_neck(model, mj, d)
    drive.hold(d, path[1])
    drive.plan(path)  # as the loop does (it plans each tick's steps): step k is path k, k + 1, k + 2

    def step(k: int) -> None:
        mujoco.mj_step1(mj, d)
        drive.apply_planned(d, k)
        reflex.apply(d)
        mujoco.mj_step2(mj, d)

    return mj, d, step, lambda: drive.pose(d)


def _place_neck(model: NeckModel, mj: mujoco.MjModel, d: mujoco.MjData) -> None:
    opt = StaticOptimizer(model)
    d.qpos[:] = opt.pose_qpos(0.0, 0.0)


def _servo(path: np.ndarray, hz: float) -> tuple[mujoco.MjModel, mujoco.MjData, Step, Callable[[], np.ndarray]]:
    """Position actuators kp = I·ω², kv = 2·I·ω on each base joint (I: its armature, which dominates its inertia)."""
    base = builtin_model().driven_base()
    spec = mujoco.MjSpec.from_string(base.xml)
    omega = 2 * math.pi * hz
    inertia = float(base.mj.dof_armature[base.base_dofs[0]])
    for joint in names.BASE_JOINTS:
        act = spec.add_actuator(name=f"{joint}_servo", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=inertia * omega**2, kv=2 * inertia * omega)
    mj = spec.compile()
    mj.opt.timestep = DT_S
    model = builtin_model().driven_base()
    d = mujoco.MjData(mj)
    d.qpos[:] = StaticOptimizer(model).pose_qpos(0.0, 0.0)
    servo_ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_servo") for j in names.BASE_JOINTS]
    qadr = [int(mj.jnt_qposadr[mj.joint(j).id]) for j in names.BASE_JOINTS]
    d.qpos[qadr] = path[1]
    d.ctrl[servo_ids] = path[1]
    reflex = _hold_neck(model, mj, d)

    def step(k: int) -> None:
        d.ctrl[servo_ids] = path[k + 2]
        mujoco.mj_step1(mj, d)
        reflex.apply(d)
        mujoco.mj_step2(mj, d)

    return mj, d, step, lambda: np.array(d.qpos[qadr])


def _weld(path: np.ndarray, timeconst_s: float) -> tuple[mujoco.MjModel, mujoco.MjData, Step, Callable[[], np.ndarray]]:
    """The base free-floating (its own mass), welded to a mocap target that follows the path."""
    source = builtin_model()
    spec = mujoco.MjSpec.from_string(source.xml)
    body = spec.body(names.BASE_BODY)
    body.mocap = False
    body.add_freejoint(name="base_free")
    target = spec.worldbody.add_body(name="base_target", mocap=True)
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_WELD,
        name1=names.BASE_BODY,
        name2="base_target",
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        solref=[timeconst_s, 1.0],
    )
    target.pos = [0.0, 0.0, 0.0]
    mj = spec.compile()
    mj.opt.timestep = DT_S
    d = mujoco.MjData(mj)
    free = int(mj.jnt_qposadr[mj.joint("base_free").id])
    opt = StaticOptimizer(source)
    neck = opt.pose_qpos(0.0, 0.0)
    d.qpos[free + 7 :] = neck[: mj.nq - free - 7]
    d.qpos[free + 3 : free + 7] = [1.0, 0.0, 0.0, 0.0]
    mocap = int(mj.body_mocapid[mj.body("base_target").id])
    base_id = mj.body(names.BASE_BODY).id

    def place(k: int) -> None:
        d.mocap_pos[mocap] = path[k, :3]
        d.mocap_quat[mocap] = base_quat(float(path[k, 3]), float(path[k, 4]))

    place(1)
    d.qpos[free : free + 3] = path[1, :3]
    d.qpos[free + 3 : free + 7] = d.mocap_quat[mocap]
    reflex = _weld_reflex(source, mj, d, opt)

    def step(k: int) -> None:
        place(k + 2)
        mujoco.mj_step1(mj, d)
        reflex.apply(d)
        mujoco.mj_step2(mj, d)

    def pose() -> np.ndarray:
        q = d.xquat[base_id]
        pitch = math.asin(max(-1.0, min(1.0, 2 * (q[0] * q[2] - q[3] * q[1]))))
        roll = math.atan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
        return np.array([*d.xpos[base_id], pitch, roll])

    return mj, d, step, pose


def _weld_reflex(source: NeckModel, mj: mujoco.MjModel, d: mujoco.MjData, opt: StaticOptimizer) -> StretchReflex:
    act = opt.solve_problem(opt.problem(opt.pose_qpos(0.0, 0.0)))[0]
    d.act[mj.actuator_actadr[source.muscle_ids]] = act
    d.ctrl[source.muscle_ids] = act
    mujoco.mj_forward(mj, d)
    reflex = StretchReflex(source)
    reflex.set_target(act, d.actuator_length[source.muscle_ids])
    return reflex


def _measure(make: Callable[[np.ndarray], Any], name: str, duration_s: float, repeats: int = 3) -> dict[str, Any]:
    path = _paths(name, duration_s)
    n = len(path) - 3
    costs: list[float] = []
    worst_m = worst_deg = 0.0
    finite = True
    for _ in range(repeats):
        _mj, d, step, pose = make(path)
        worst_m = worst_deg = 0.0
        t0 = time.perf_counter()
        for k in range(n):
            step(k)
            miss = pose() - path[k + 2]
            worst_m = max(worst_m, float(np.linalg.norm(miss[:3])))
            worst_deg = max(worst_deg, math.degrees(float(np.hypot(miss[3], miss[4]))))
        costs.append((time.perf_counter() - t0) / n * 1e6)
        finite = (
            finite and bool(np.all(np.isfinite(d.qpos))) and d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
        )
    return {
        "scenario": name,
        "seconds": duration_s,
        "max_error_mm": worst_m * 1e3 if finite else None,
        "max_error_deg": worst_deg if finite else None,
        "stable": finite,
        "us_per_step_median": float(np.median(costs)),
        "us_per_step_spread": [float(min(costs)), float(max(costs))],
    }


def run_base_drive_bench(out: Path, duration_s: float = 6.0, repeats: int = 3) -> dict[str, Any]:
    methods: dict[str, Callable[[np.ndarray], Any]] = {"computed_torque": _computed_torque}
    for hz in SERVO_HZ:
        methods[f"position_servo_{hz:g}hz"] = functools.partial(_servo, hz=hz)
    for tc in WELD_TIMECONST_S:
        methods[f"weld_mocap_timeconst_{tc * 1e3:g}ms"] = functools.partial(_weld, timeconst_s=tc)
    rows = []
    for method, make in methods.items():
        for name in SCENARIOS:
            row = {"method": method, **_measure(make, name, duration_s, repeats)}
            rows.append(row)
            print(
                f"{method:>28} {name:<14} max error {row['max_error_mm']} mm / {row['max_error_deg']} deg, "
                f"{row['us_per_step_median']:.1f} us/step",
                flush=True,
            )
    ours = [r for r in rows if r["method"] == "computed_torque"]
    checks: dict[str, Any] = {
        "computed_torque_within_0_1_mm_0_05_deg": check(
            all(r["stable"] and r["max_error_mm"] <= 0.1 and r["max_error_deg"] <= 0.05 for r in ours),
            rows=ours,
        )
    }
    checks["verdict"] = verdict(checks.values())
    report = {"bench": "base_drive", "dt_s": DT_S, "rows": rows, "acceptance": checks}
    plot_base_drive(rows, out.with_suffix(".png"))
    report["plot"] = str(out.with_suffix(".png"))
    return report


def plot_base_drive(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r["method"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    width = 0.8 / len(scenarios)
    for key, ax, label, limit in (
        ("max_error_mm", axes[0], "max position error (mm, log)", 0.1),
        ("max_error_deg", axes[1], "max angle error (deg, log)", 0.05),
    ):
        for i, s in enumerate(scenarios):
            vals = [next(r[key] for r in rows if r["method"] == m and r["scenario"] == s) or np.nan for m in methods]
            ax.bar(np.arange(len(methods)) + i * width, np.maximum(np.asarray(vals, dtype=float), 1e-9), width, label=s)
        ax.axhline(limit, color="red", lw=1, ls="--", label=f"target {limit:g}")
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(methods)) + 0.4 - width / 2)
        ax.set_xticklabels(methods, rotation=25, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("driving the shoulder base along the wagon paths (1 ms steps; missing bar: unstable)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
