"""MJCF builder: the anatomy table -> a standalone MuJoCo model (never a hand-edited XML).

Muscle length ranges are not left to MuJoCo's automatic computation (slow, and about twice as wide as the
poses reached): a kinematic pass of the same model sweeps the IK poses over the head's range of motion and
stores the tendon length range of every muscle in the XML, so the exported file is self-contained.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable

import mujoco
import numpy as np

from neckhead.biomech import names
from neckhead.biomech.anatomy import Anatomy, Body, Vec3
from neckhead.biomech.split_ik import chain_order, split_head_rotation

LENGTH_RANGE_PADDING = 0.05
"""Fraction of the swept tendon-length span added on each side of a muscle's length range."""

_GEOM_RGBA = {"bone": "0.92 0.88 0.78 1", "eye": "0.97 0.97 0.97 1", "iris": "0.2 0.35 0.6 1"}


def _fmt(values: Iterable[float]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _point_label(index: int, n_points: int) -> str:
    """Path-point role used in site names: origin, via<k>, insertion."""
    return "origin" if index == 0 else "insertion" if index == n_points - 1 else f"via{index}"


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _frame_origin(anatomy: Anatomy, body: Body) -> Vec3:
    """World position (neutral) of a body's frame: its joint centre, or the world origin for the base."""
    joint = anatomy.joint_of(body.name)
    return joint.centre_m if joint else (0.0, 0.0, 0.0)


def _add_body(parent_el: ET.Element, anatomy: Anatomy, body: Body, parent_origin: Vec3) -> None:
    origin = _frame_origin(anatomy, body)
    attrs = {"name": body.name, "pos": _fmt(_sub(origin, parent_origin))}
    if body.mocap:
        attrs["mocap"] = "true"
    el = ET.SubElement(parent_el, "body", attrs)
    if not body.mocap:
        ET.SubElement(
            el,
            "inertial",
            {
                "pos": _fmt(_sub(body.com_m, origin)),
                "mass": f"{body.mass_kg:.6g}",
                "diaginertia": _fmt(body.inertia_kgm2),
            },
        )
    joint = anatomy.joint_of(body.name)
    if joint is not None:
        ET.SubElement(
            el,
            "joint",
            {
                "name": joint.name,
                "type": "ball",
                "range": f"0 {math.radians(joint.limit_deg):.6g}",
                "stiffness": f"{joint.stiffness_nm_per_rad:.6g}",
                "damping": f"{joint.damping_nms_per_rad:.6g}",
                "armature": f"{joint.armature_kgm2:.6g}",
            },
        )
    _add_visual_geoms(el, body, origin)
    for muscle in anatomy.muscles:
        for idx, point in enumerate(muscle.path):
            if point.body == body.name:
                ET.SubElement(
                    el,
                    "site",
                    {
                        "name": names.site_name(muscle.name, _point_label(idx, len(muscle.path))),
                        "pos": _fmt(_sub(point.pos_m, origin)),
                        "size": "0.0015",
                        "group": "3",
                    },
                )
    if body.name == names.HEAD_BODY:
        ET.SubElement(el, "site", {"name": names.HEAD_IMU_SITE, "pos": "0 0 0", "size": "0.004", "group": "3"})
        for eye in anatomy.eyes:
            _add_eye(
                el,
                eye.name,
                _sub(eye.centre_m, origin),
                eye.radius_m,
                eye.mass_kg,
                eye.yaw_range_deg,
                eye.pitch_range_deg,
            )
    for child in anatomy.bodies:
        if child.parent == body.name:
            _add_body(el, anatomy, child, origin)


def _add_visual_geoms(el: ET.Element, body: Body, origin: Vec3) -> None:
    com = _sub(body.com_m, origin)
    if body.mocap:
        ET.SubElement(
            el,
            "geom",
            {
                "name": f"{body.name}_geom",
                "type": "box",
                "size": "0.06 0.14 0.05",
                "pos": "-0.06 0 -0.07",
                "rgba": "0.8 0.7 0.6 0.4",
            },
        )
    elif body.name == names.HEAD_BODY:
        ET.SubElement(
            el,
            "geom",
            {
                "name": f"{body.name}_geom",
                "type": "ellipsoid",
                "size": "0.095 0.075 0.085",
                "pos": _fmt(com),
                "rgba": "0.92 0.88 0.78 0.5",
            },
        )
    else:
        ET.SubElement(
            el,
            "geom",
            {
                "name": f"{body.name}_geom",
                "type": "cylinder",
                "size": "0.012 0.006",
                "pos": _fmt(com),
                "rgba": _GEOM_RGBA["bone"],
            },
        )


def _add_eye(
    el: ET.Element,
    name: str,
    pos: Vec3,
    radius: float,
    mass: float,
    yaw_range_deg: tuple[float, float],
    pitch_range_deg: tuple[float, float],
) -> None:
    eye = ET.SubElement(el, "body", {"name": name, "pos": _fmt(pos)})
    inertia = 0.4 * mass * radius**2
    ET.SubElement(eye, "inertial", {"pos": "0 0 0", "mass": f"{mass:.6g}", "diaginertia": _fmt([inertia] * 3)})
    ET.SubElement(
        eye,
        "joint",
        {
            "name": f"{name}_yaw",
            "type": "hinge",
            "axis": "0 0 1",
            "range": _fmt(math.radians(v) for v in yaw_range_deg),
            "damping": "1e-4",
        },
    )
    ET.SubElement(
        eye,
        "joint",
        {
            "name": f"{name}_pitch",
            "type": "hinge",
            "axis": "0 -1 0",
            "range": _fmt(math.radians(v) for v in pitch_range_deg),
            "damping": "1e-4",
        },
    )
    ET.SubElement(
        eye, "geom", {"name": f"{name}_geom", "type": "sphere", "size": f"{radius:.6g}", "rgba": _GEOM_RGBA["eye"]}
    )
    ET.SubElement(
        eye,
        "geom",
        {
            "name": f"{name}_iris",
            "type": "cylinder",
            "size": f"{radius * 0.45:.6g} 0.001",
            "pos": f"{radius:.6g} 0 0",
            "zaxis": "1 0 0",
            "rgba": _GEOM_RGBA["iris"],
        },
    )


def mjcf_xml(anatomy: Anatomy, length_ranges: np.ndarray | None = None) -> str:
    """The model as MJCF text; with no length ranges, placeholders (for the kinematic sweep only)."""
    root = ET.Element("mujoco", {"model": anatomy.name})
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true"})
    option = ET.SubElement(
        root, "option", {"timestep": "0.001", "integrator": "implicitfast", "gravity": _fmt(anatomy.gravity_m_s2)}
    )
    ET.SubElement(option, "flag", {"contact": "disable"})
    ET.SubElement(ET.SubElement(root, "visual"), "global", {"offwidth": "1280", "offheight": "960"})
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", {"contype": "0", "conaffinity": "0", "group": "1"})
    ET.SubElement(default, "tendon", {"width": "0.0012", "rgba": "0.75 0.2 0.2 1"})
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", {"pos": "0.6 0.3 0.8", "dir": "-0.6 -0.3 -0.6", "directional": "true"})
    for body in anatomy.bodies:
        if body.parent == "world":
            _add_body(world, anatomy, body, (0.0, 0.0, 0.0))
    tendons = ET.SubElement(root, "tendon")
    actuators = ET.SubElement(root, "actuator")
    tau_act, tau_deact = anatomy.activation_time_constants_s
    for idx, muscle in enumerate(anatomy.muscles):
        spatial = ET.SubElement(tendons, "spatial", {"name": names.tendon_name(muscle.name)})
        for pidx in range(len(muscle.path)):
            ET.SubElement(spatial, "site", {"site": names.site_name(muscle.name, _point_label(pidx, len(muscle.path)))})
        lr = (0.0, 1.0) if length_ranges is None else (float(length_ranges[idx, 0]), float(length_ranges[idx, 1]))
        ET.SubElement(
            actuators,
            "muscle",
            {
                "name": muscle.name,
                "tendon": names.tendon_name(muscle.name),
                "force": f"{muscle.max_force_n:.6g}",
                "lengthrange": _fmt(lr),
                "range": _fmt(anatomy.muscle_operating_range),
                "timeconst": _fmt((tau_act, tau_deact)),
                "group": "0",
            },
        )
    for joint in names.EYE_JOINTS:
        ET.SubElement(
            actuators,
            "position",
            {"name": joint, "joint": joint, "kp": "0.05", "dampratio": "1", "ctrlrange": "-1 1", "group": "1"},
        )
    sensors = ET.SubElement(root, "sensor")
    ET.SubElement(sensors, "gyro", {"name": names.HEAD_GYRO, "site": names.HEAD_IMU_SITE})
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def sweep_length_ranges(anatomy: Anatomy, model: mujoco.MjModel, samples_per_axis: int = 25) -> np.ndarray:
    """Tendon length range of every muscle over IK poses spanning the head's whole range of motion."""
    data = mujoco.MjData(model)
    hr = anatomy.head_range
    yaws = np.radians(np.linspace(-hr.yaw_deg, hr.yaw_deg, samples_per_axis))
    pitches = np.radians(np.linspace(-hr.pitch_down_deg, hr.pitch_up_deg, samples_per_axis))
    level_qadr = [model.jnt_qposadr[model.joint(j.name).id] for j in chain_order(anatomy)]
    tendon_ids = [model.tendon(names.tendon_name(m.name)).id for m in anatomy.muscles]
    lo = np.full(len(tendon_ids), np.inf)
    hi = np.full(len(tendon_ids), -np.inf)
    for yaw in yaws:
        for pitch in pitches:
            for adr, quat in zip(level_qadr, split_head_rotation(anatomy, float(yaw), float(pitch)), strict=True):
                data.qpos[adr : adr + 4] = quat
            mujoco.mj_kinematics(model, data)
            mujoco.mj_tendon(model, data)
            lengths = data.ten_length[tendon_ids]
            lo = np.minimum(lo, lengths)
            hi = np.maximum(hi, lengths)
    pad = LENGTH_RANGE_PADDING * (hi - lo)
    return np.stack([lo - pad, hi + pad], axis=1)


def build_mjcf(anatomy: Anatomy) -> str:
    """The finished, standalone MJCF of an anatomy (length ranges computed and stored)."""
    kinematic = mujoco.MjModel.from_xml_string(mjcf_xml(anatomy))
    return mjcf_xml(anatomy, sweep_length_ranges(anatomy, kinematic))
