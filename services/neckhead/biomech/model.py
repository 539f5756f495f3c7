"""A loaded neck model with every id resolved once: the built-in neck72 or a third-party MJCF.

Whatever the model, the rest of the core sees the same things: a base body (the shoulders, a mocap body
whose orientation sets the shoulder tilt), a head body, the chain of joints between them, the muscle
actuators, and a coupling map from the chain's independent coordinates to its qpos (identity for neck72;
joint equality constraints such as neck6d's vertebral couplers make some coordinates dependent).
"""

from __future__ import annotations

import functools
import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from neckhead.biomech import names
from neckhead.biomech.anatomy import Anatomy, load_anatomy
from neckhead.biomech.frames import base_quat
from neckhead.biomech.mjcf import build_mjcf
from neckhead.errors import NeckheadError

JNT_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
JNT_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
JNT_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
"""MuJoCo's joint types as the ints that `MjModel.jnt_type` holds (defined once; the IK and the loop use them)."""


class ModelError(NeckheadError, ValueError):
    """The model cannot be used: unknown name, missing muscles or bodies, unsupported structure."""


@dataclass(frozen=True)
class JointCoupling:
    """q[dep] - q0[dep] = polynomial(q[ind] - q0[ind]) from a MuJoCo joint equality (polycoef c0..c4)."""

    dependent_qadr: int
    independent_qadr: int
    polycoef: tuple[float, float, float, float, float]


@dataclass
class NeckModel:
    """MuJoCo model plus resolved ids; `mj` is shared, create one MjData per thread."""

    mj: mujoco.MjModel
    name: str
    xml: str
    head_body_id: int
    base_body_id: int
    chain_joint_ids: tuple[int, ...]
    """Joints between base (exclusive) and head (inclusive), bottom up."""
    muscle_ids: np.ndarray
    eye_actuator_ids: np.ndarray
    couplings: tuple[JointCoupling, ...]
    anatomy: Anatomy | None = None
    compat_fixes: tuple[str, ...] = ()
    source: str = "builtin"
    head_forward_local: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    """The head body's axis that points forward (world +x) in the neutral posture."""
    # derived
    _dep: np.ndarray = field(init=False, repr=False)
    _ind: np.ndarray = field(init=False, repr=False)
    _poly: np.ndarray = field(init=False, repr=False)
    _constant_coupling: np.ndarray | None = field(init=False, repr=False)
    neck_dofs: np.ndarray = field(init=False)
    independent_qadr: np.ndarray = field(init=False)
    chain_qadr: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        m = self.mj
        dofs: list[int] = []
        qadr: list[int] = []
        for j in self.chain_joint_ids:
            width = {JNT_BALL: 3, JNT_HINGE: 1, JNT_SLIDE: 1}.get(int(m.jnt_type[j]))
            if width is None:
                raise ModelError(f"joint {m.joint(j).name!r} between base and head is a free joint")
            dofs += list(range(m.jnt_dofadr[j], m.jnt_dofadr[j] + width))
            qadr += list(range(m.jnt_qposadr[j], m.jnt_qposadr[j] + (4 if width == 3 else 1)))
        self.neck_dofs = np.array(dofs, dtype=np.int64)
        self.chain_qadr = np.array(qadr, dtype=np.int64)
        dependent = {c.dependent_qadr for c in self.couplings}
        self.independent_qadr = np.array([a for a in qadr if a not in dependent], dtype=np.int64)
        self._dep = np.array([c.dependent_qadr for c in self.couplings], dtype=np.int64)
        self._ind = np.array([c.independent_qadr for c in self.couplings], dtype=np.int64)
        self._poly = np.array([c.polycoef for c in self.couplings], dtype=np.float64).reshape(-1, 5)
        linear = not np.any(self._poly[:, 2:])
        self._constant_coupling = self._build_coupling_matrix(self.mj.qpos0) if linear else None

    @property
    def anatomy_hash(self) -> str:
        if self.anatomy is not None:
            return self.anatomy.digest()
        return hashlib.sha256(self.xml.encode()).hexdigest()

    @functools.cached_property
    def eye_midpoint_neutral_m(self) -> np.ndarray:
        """World midpoint of the eyes at qpos0 on level shoulders (the head body's origin for a model without eyes):
        where gaze is measured from before anything moves; read-only."""
        data = mujoco.MjData(self.mj)
        mujoco.mj_kinematics(self.mj, data)
        m = self.mj
        eyes = sorted({int(m.jnt_bodyid[m.actuator_trnid[a, 0]]) for a in self.eye_actuator_ids})
        out: np.ndarray = data.xpos[eyes or [self.head_body_id]].mean(axis=0)
        out.setflags(write=False)
        return out

    @property
    def has_ball_chain(self) -> bool:
        return all(self.mj.jnt_type[j] == JNT_BALL for j in self.chain_joint_ids)

    @property
    def n_muscles(self) -> int:
        return len(self.muscle_ids)

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return tuple(self.mj.actuator(int(i)).name for i in self.muscle_ids)

    def apply_couplings(self, qpos: np.ndarray) -> None:
        """Set every dependent coordinate from its independent one (in place)."""
        if self._dep.size:
            qpos0 = self.mj.qpos0
            x = qpos[self._ind] - qpos0[self._ind]  # MuJoCo: y - y0 = poly(x - x0), relative to qpos0
            c = self._poly
            qpos[self._dep] = qpos0[self._dep] + c[:, 0] + x * (c[:, 1] + x * (c[:, 2] + x * (c[:, 3] + x * c[:, 4])))

    def coupling_matrix(self, qpos: np.ndarray) -> np.ndarray:
        """d(neck dof velocities)/d(independent velocities) at qpos: (n_neck_dofs, n_independent).

        Constant (computed once) when every coupling is linear, as for neck72 (none) and neck6d.
        """
        if self._constant_coupling is not None:
            return self._constant_coupling
        return self._build_coupling_matrix(qpos)

    def _build_coupling_matrix(self, qpos: np.ndarray) -> np.ndarray:
        """Only hinge/slide coordinates can be coupled, so for those qpos and dof indices coincide."""
        m = self.mj
        dof_of_qadr: dict[int, int] = {}
        for j in self.chain_joint_ids:
            if m.jnt_type[j] != JNT_BALL:
                dof_of_qadr[int(m.jnt_qposadr[j])] = int(m.jnt_dofadr[j])
        col_of_dof: dict[int, int] = {}
        col = 0
        rows = {int(d): r for r, d in enumerate(self.neck_dofs)}
        for j in self.chain_joint_ids:
            qa = int(m.jnt_qposadr[j])
            width = 3 if m.jnt_type[j] == JNT_BALL else 1
            if width == 1 and qa not in self.independent_qadr:
                continue
            for k in range(width):
                col_of_dof[int(m.jnt_dofadr[j]) + k] = col
                col += 1
        mat = np.zeros((len(self.neck_dofs), col))
        for dof, c in col_of_dof.items():
            mat[rows[dof], c] = 1.0
        for cpl in self.couplings:
            x = qpos[cpl.independent_qadr] - self.mj.qpos0[cpl.independent_qadr]
            slope = sum(p * k * x ** (p - 1) for p, k in enumerate(cpl.polycoef) if p > 0)
            mat[rows[dof_of_qadr[cpl.dependent_qadr]], col_of_dof[dof_of_qadr[cpl.independent_qadr]]] = slope
        return mat

    def set_shoulder_tilt(self, data: mujoco.MjData, pitch_rad: float, roll_rad: float) -> None:
        """Orient the mocap shoulder base: pitch about +y (top forward), then roll about +x (left up).

        The tilt is applied in the world on top of the base's neutral orientation (neck6d's base frame is the
        OpenSim y-up frame, rotated 90° in the world), so level shoulders keep the model's neutral posture.
        """
        mocap = self.mj.body_mocapid[self.base_body_id]
        mujoco.mju_mulQuat(data.mocap_quat[mocap], base_quat(pitch_rad, roll_rad), self.mj.body_quat[self.base_body_id])

    def info(self) -> dict[str, Any]:
        m = self.mj
        layers: dict[str, int] = {}
        if self.anatomy is not None:
            for mus in self.anatomy.muscles:
                layers[mus.layer] = layers.get(mus.layer, 0) + 1
        chain = [m.joint(j).name for j in self.chain_joint_ids]
        types = {JNT_BALL: "ball", JNT_HINGE: "hinge", JNT_SLIDE: "slide"}
        return {
            "model": self.name,
            "source": self.source,
            "anatomy_hash": self.anatomy_hash,
            "mujoco_version": mujoco.__version__,
            "bodies": [m.body(b).name for b in range(1, m.nbody)],
            "base_body": m.body(self.base_body_id).name,
            "head_body": m.body(self.head_body_id).name,
            "neck_joints": [
                {"name": n, "type": types[int(m.jnt_type[j])]} for n, j in zip(chain, self.chain_joint_ids, strict=True)
            ],
            "n_ball_joints": int(sum(m.jnt_type[j] == JNT_BALL for j in self.chain_joint_ids)),
            "neck_dofs": len(self.neck_dofs),
            "independent_dofs": len(self.neck_dofs) - len(self.couplings),
            "coupling_constraints": len(self.couplings),
            "muscles": {"total": self.n_muscles, "by_layer": layers},
            "muscle_order": list(self.muscle_names),
            "eyes": {
                "joints": [m.joint(int(m.actuator_trnid[a, 0])).name for a in self.eye_actuator_ids],
                "dofs": len(self.eye_actuator_ids),
            },
            "nq": m.nq,
            "nv": m.nv,
            "nu": m.nu,
            "ntendon": m.ntendon,
            "timestep_s": m.opt.timestep,
            "compat_fixes": list(self.compat_fixes),
        }


def _chain(m: mujoco.MjModel, base_id: int, head_id: int) -> tuple[int, ...]:
    bodies = []
    b = head_id
    while b != base_id:
        if b == 0:
            raise ModelError(
                f"head body {m.body(head_id).name!r} is not a descendant of base body {m.body(base_id).name!r}"
            )
        bodies.append(b)
        b = int(m.body_parentid[b])
    joints: list[int] = []
    for body in reversed(bodies):
        joints += range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body])
    if not joints:
        raise ModelError("no joints between the base and the head body")
    return tuple(joints)


def _muscle_actuators(m: mujoco.MjModel) -> np.ndarray:
    ids = [
        a
        for a in range(m.nu)
        if m.actuator_gaintype[a] == int(mujoco.mjtGain.mjGAIN_MUSCLE)
        and m.actuator_trntype[a] == int(mujoco.mjtTrn.mjTRN_TENDON)
    ]
    return np.array(ids, dtype=np.int64)


def _couplings(m: mujoco.MjModel, chain: tuple[int, ...]) -> tuple[JointCoupling, ...]:
    chain_set = set(chain)
    out = []
    for e in range(m.neq):
        if m.eq_type[e] != int(mujoco.mjtEq.mjEQ_JOINT) or not m.eq_active0[e]:
            continue
        j1, j2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        if j1 not in chain_set:
            continue
        if j2 < 0 or j2 not in chain_set:
            raise ModelError(
                f"equality {m.equality(e).name!r} locks neck joint {m.joint(j1).name!r} to a constant: not supported"
            )
        coef = tuple(float(c) for c in m.eq_data[e, :5])
        out.append(JointCoupling(int(m.jnt_qposadr[j1]), int(m.jnt_qposadr[j2]), coef))  # type: ignore[arg-type]
    return tuple(out)


def _finish(
    mj: mujoco.MjModel,
    name: str,
    xml: str,
    head: str,
    base: str,
    *,
    anatomy: Anatomy | None = None,
    compat_fixes: tuple[str, ...] = (),
    source: str = "builtin",
) -> NeckModel:
    ids = {}
    for role, body in (("head", head), ("base", base)):
        bid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            known = ", ".join(mj.body(b).name for b in range(1, mj.nbody))
            raise ModelError(f"{role} body {body!r} not found in the model; bodies: {known}")
        ids[role] = bid
    if mj.body_mocapid[ids["base"]] < 0:
        raise ModelError(f"base body {base!r} must be a mocap body")
    chain = _chain(mj, ids["base"], ids["head"])
    muscles = _muscle_actuators(mj)
    if len(muscles) == 0:
        raise ModelError(f"model {name!r} has no muscle actuators (gaintype muscle on a tendon)")
    eyes = np.array([a for a in range(mj.nu) if mj.actuator(a).name in names.EYE_ACTUATORS], dtype=np.int64)
    data = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, data)
    head_rot = data.xmat[ids["head"]].reshape(3, 3)
    return NeckModel(
        mj=mj,
        name=name,
        xml=xml,
        head_body_id=ids["head"],
        base_body_id=ids["base"],
        chain_joint_ids=chain,
        muscle_ids=muscles,
        eye_actuator_ids=eyes,
        couplings=_couplings(mj, chain),
        anatomy=anatomy,
        compat_fixes=compat_fixes,
        source=source,
        head_forward_local=head_rot.T @ np.array([1.0, 0.0, 0.0]),
    )


def builtin_model(anatomy: Anatomy | None = None) -> NeckModel:
    """The neck72 model built from its anatomy table."""
    anatomy = anatomy or load_anatomy()
    xml = build_mjcf(anatomy)
    return _finish(
        mujoco.MjModel.from_xml_string(xml), anatomy.name, xml, names.HEAD_BODY, names.BASE_BODY, anatomy=anatomy
    )


def _compat_xml(text: str) -> tuple[str, list[str]]:
    """Apply documented MuJoCo-4 compatibility fixes to an MJCF text; each fix is reported, none changes physics."""
    root = ET.fromstring(text)
    fixes = []
    option = root.find("option")
    if option is not None and "collision" in option.attrib:
        value = option.attrib.pop("collision")
        fixes.append(
            f'removed <option collision="{value}">: MuJoCo 4 dropped the attribute (it only selected which '
            "contacts to test; neckhead disables contacts anyway)"
        )
    return ET.tostring(root, encoding="unicode"), fixes


def load_mjcf(path: Path, head_body: str, base_body: str) -> NeckModel:
    """Load a third-party MJCF (bring your own model) and prepare it as a neck model.

    Fixes, each listed in `compat_fixes`: MuJoCo-4 XML compatibility; contacts disabled (overlapping bone meshes
    would add contact forces to the statics); the base body's own joints and the equalities that lock them are
    removed and the base made a mocap body (the model's shoulders are held, as those locks intended); keyframes
    dropped (their qpos size changes).
    """
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    spec, fixes = _parse_spec(path)
    spec.meshdir = os.path.join(str(path.parent.resolve()), spec.meshdir or "")
    spec.texturedir = os.path.join(str(path.parent.resolve()), spec.texturedir or "")
    base = _find_bodies(spec, path, head_body, base_body)
    if not base.mocap:
        fixes.extend(_hold_base(spec, base, base_body))
    for key in list(spec.keys):
        spec.delete(key)
        fixes.append(f"keyframe {key.name!r} dropped (qpos size changed)")
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    fixes.append("contacts disabled (overlapping bone meshes would add contact forces)")
    try:
        mj = spec.compile()
    except ValueError as exc:
        raise ModelError(f"{path}: MuJoCo cannot compile it: {exc}") from exc
    xml = spec.to_xml()
    return _finish(mj, path.stem, xml, head_body, base_body, compat_fixes=tuple(fixes), source=str(path))


def _parse_spec(path: Path) -> tuple[mujoco.MjSpec, list[str]]:
    """The file's MjSpec, retried once with the MuJoCo-4 compatibility fixes (returned) when it does not parse."""
    text = path.read_text()
    try:
        return mujoco.MjSpec.from_string(text), []
    except ValueError as exc:
        text, fixes = _compat_xml(text)
        if not fixes:
            raise ModelError(f"{path}: MuJoCo cannot parse it: {exc}") from exc
        try:
            return mujoco.MjSpec.from_string(text), fixes
        except ValueError as exc2:
            raise ModelError(f"{path}: MuJoCo cannot parse it even after {fixes}: {exc2}") from exc2


def _find_bodies(spec: mujoco.MjSpec, path: Path, head_body: str, base_body: str) -> mujoco.MjsBody:
    """The base body; both it and the head body must exist."""
    base = spec.body(base_body)
    if base is None:
        known = ", ".join(b.name for b in spec.bodies if b.name)
        raise ModelError(f"base body {base_body!r} not found in {path}; bodies: {known}")
    if spec.body(head_body) is None:
        known = ", ".join(b.name for b in spec.bodies if b.name)
        raise ModelError(f"head body {head_body!r} not found in {path}; bodies: {known}")
    return base


def _hold_base(spec: mujoco.MjSpec, base: mujoco.MjsBody, base_body: str) -> list[str]:
    """Make a non-mocap base a mocap body: its joints and the equalities that lock them removed (the fix listed)."""
    if base.parent is not None and base.parent.name != "world":
        raise ModelError(f"base body {base_body!r} must be a child of the world body")
    locked = {j.name for j in base.joints}
    for eq in list(spec.equalities):
        if eq.name1 in locked or eq.name2 in locked:
            spec.delete(eq)
    for joint in list(base.joints):
        spec.delete(joint)
    base.mocap = True
    if not locked:
        return []
    return [
        f"base body {base_body!r}: joints {sorted(locked)} and their lock equalities removed, "
        "body made mocap (shoulders held, as the locks intended)"
    ]


def load_model(mjcf: Path | None = None, head_body: str | None = None, base_body: str | None = None) -> NeckModel:
    """The built-in model, or a third-party MJCF when a path is given (then both body names are required)."""
    if mjcf is None:
        return builtin_model()
    if not head_body or not base_body:
        raise ModelError("--mjcf needs --head-body and --base-body")
    return load_mjcf(mjcf, head_body, base_body)
