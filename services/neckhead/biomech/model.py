"""A loaded neck model with every id resolved once: the built-in neck72 or a third-party MJCF.

Whatever the model, the rest of the core sees the same things: a base body (the shoulders), a head body, the
chain of joints between them, the muscle actuators, and a coupling map from the chain's independent coordinates to
its qpos (identity for neck72; joint equality constraints such as neck6d's vertebral couplers make some coordinates
dependent).

The base comes in two forms (docs/model.md, "The shoulder base"). In the loaded model it is a mocap body whose
orientation sets the shoulder tilt: the statics and the data farm hold the base fixed by definition, and their
qpos (recorded in every shard) stays what it always was. `NeckModel.driven_base()` derives, for any model, the
variant the closed loop simulates: the same bodies, masses and muscles, with the base on five joints
(`names.BASE_JOINTS`: slides x, y, z, hinges pitch and roll) that `neckhead.biomech.base_drive` moves along the
scenario's path, so the wagon's accelerations reach the neck through the dynamics, and an accelerometer at the
base's pivot (`names.BASE_ACCELEROMETER`) that senses them.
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
    base_joint_ids: tuple[int, ...] = ()
    """The driven base's joints in `names.BASE_JOINTS` order; empty for a mocap base."""
    identity_hash: str | None = None
    """The anatomy hash of the model this one was derived from (a driven-base variant is the same anatomy)."""
    # derived
    _dep: np.ndarray = field(init=False, repr=False)
    _ind: np.ndarray = field(init=False, repr=False)
    _poly: np.ndarray = field(init=False, repr=False)
    _constant_coupling: np.ndarray | None = field(init=False, repr=False)
    neck_dofs: np.ndarray = field(init=False)
    independent_qadr: np.ndarray = field(init=False)
    chain_qadr: np.ndarray = field(init=False)
    base_dofs: np.ndarray = field(init=False)
    """dof (= qpos) addresses of the driven base's joints, in `names.BASE_JOINTS` order (empty for a mocap base)."""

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
        self.base_dofs = np.array([int(m.jnt_dofadr[j]) for j in self.base_joint_ids], dtype=np.int64)

    @property
    def anatomy_hash(self) -> str:
        if self.identity_hash is not None:
            return self.identity_hash
        if self.anatomy is not None:
            return self.anatomy.digest()
        return hashlib.sha256(self.xml.encode()).hexdigest()

    @property
    def is_driven(self) -> bool:
        """True for the driven-base variant (base on joints), False for the mocap base."""
        return bool(self.base_joint_ids)

    def driven_base(self) -> NeckModel:
        """The variant the closed loop simulates: the base on `names.BASE_JOINTS` (built once, then cached)."""
        if self.is_driven:
            return self
        cached = self.__dict__.get("_driven_variant")
        if cached is None:
            cached = _driven_variant(self)
            self.__dict__["_driven_variant"] = cached
        return cached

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
        """Orient the shoulder base: pitch about +y (top forward), then roll about +x (left up).

        The tilt is applied in the world on top of the base's neutral orientation (neck6d's base frame is the
        OpenSim y-up frame, rotated 90° in the world), so level shoulders keep the model's neutral posture. A
        driven base gets the angles on its pitch and roll hinges (whose axes were built so that this is the same
        orientation); its position is left as it is.
        """
        if self.is_driven:
            data.qpos[self.base_dofs[3]] = pitch_rad
            data.qpos[self.base_dofs[4]] = roll_rad
            return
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
    identity_hash: str | None = None,
) -> NeckModel:
    ids = {}
    for role, body in (("head", head), ("base", base)):
        bid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            known = ", ".join(mj.body(b).name for b in range(1, mj.nbody))
            raise ModelError(f"{role} body {body!r} not found in the model; bodies: {known}")
        ids[role] = bid
    base_joints = _base_joints(mj, ids["base"], base)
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
        base_joint_ids=base_joints,
        identity_hash=identity_hash,
    )


def _base_joints(mj: mujoco.MjModel, base_id: int, base: str) -> tuple[int, ...]:
    """The driven base's joints (`names.BASE_JOINTS`, in order), or () for a mocap base; anything else is refused."""
    first, count = int(mj.body_jntadr[base_id]), int(mj.body_jntnum[base_id])
    if mj.body_mocapid[base_id] >= 0:
        return ()
    joint_names = tuple(mj.joint(j).name for j in range(first, first + count))
    if joint_names != names.BASE_JOINTS:
        raise ModelError(
            f"base body {base!r} must be a mocap body or carry exactly the joints {names.BASE_JOINTS}, "
            f"has {joint_names}"
        )
    return tuple(range(first, first + count))


BASE_ARMATURE = 1.0e4
"""Inertia added to each base joint (kg on the slides, kg·m² on the hinges): the wagon is heavy next to the head, so
the neck's reaction barely moves it and the drive's one-step-old coupling term converges (with neck72's 3.4 kg
thorax alone it diverged within 3 ms: the carried neck and head outweigh it); its mass never reaches the neck, the
drive imposes the path whatever it is."""

_SLIDE_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
_HINGE_AXES = ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0))
"""World axes of the base joints at the neutral posture: slides x, y, z, then pitch about y and roll about x."""


def _driven_variant(model: NeckModel) -> NeckModel:
    """`model` with its mocap base on the five `names.BASE_JOINTS` and an accelerometer at the base's pivot.

    MuJoCo applies a body's joints in order, each in the frame the previous ones left, on top of the body's neutral
    orientation R0; a joint axis a (body frame) therefore turns about R0·a in the world. Axes R0ᵀ·e give slides
    along world x, y, z and hinges R0·R_{R0ᵀe_y}(p)·R_{R0ᵀe_x}(r) = R_y(p)·R_x(r)·R0: exactly the mocap tilt of
    `set_shoulder_tilt`. Each base joint gets BASE_ARMATURE; the base body keeps whatever mass MuJoCo gives it.
    """
    spec = mujoco.MjSpec.from_string(model.xml)
    base_name = model.mj.body(model.base_body_id).name
    base = spec.body(base_name)
    rot0 = np.zeros(9)
    mujoco.mju_quat2Mat(rot0, model.mj.body_quat[model.base_body_id])
    r0 = rot0.reshape(3, 3)
    base.mocap = False
    kinds = [mujoco.mjtJoint.mjJNT_SLIDE] * 3 + [mujoco.mjtJoint.mjJNT_HINGE] * 2
    for name, kind, axis in zip(names.BASE_JOINTS, kinds, (*_SLIDE_AXES, *_HINGE_AXES), strict=True):
        joint = base.add_joint(name=name, type=kind, axis=r0.T @ np.array(axis), pos=[0.0, 0.0, 0.0])
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE  # a model's joint defaults (neck6d's) must not apply
        joint.armature, joint.frictionloss = BASE_ARMATURE, 0.0
        joint.stiffness, joint.damping = np.zeros(3), np.zeros(3)  # 3-vectors in MuJoCo 4
    inv = np.zeros(4)
    mujoco.mju_negQuat(inv, model.mj.body_quat[model.base_body_id])
    base.add_site(name=names.BASE_IMU_SITE, pos=[0.0, 0.0, 0.0], quat=inv)
    spec.add_sensor(
        name=names.BASE_ACCELEROMETER,
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=names.BASE_IMU_SITE,
    )
    try:
        mj = spec.compile()
    except ValueError as exc:
        raise ModelError(f"model {model.name!r}: the driven-base variant does not compile: {exc}") from exc
    head = model.mj.body(model.head_body_id).name
    return _finish(
        mj,
        model.name,
        spec.to_xml(),
        head,
        base_name,
        anatomy=model.anatomy,
        compat_fixes=model.compat_fixes,
        source=model.source,
        identity_hash=model.anatomy_hash,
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
