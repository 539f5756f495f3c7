"""The stream's messages: the Scene of a model and the Frames of a running loop, encoded once per session.

Wire protocol (proto/neckhead/v1/sim.proto; Python: `neckhead.simulation.wire.sim_pb2`)
--------------------------------------------------------------------------------------
1. `POST /v1/sessions {"model"?, "controller"?, "scenario"?}` -> 201 `{"id", ..., "stream": "/v1/sessions/ID/stream"}`.
2. Open the WebSocket `ws://HOST:PORT/v1/sessions/ID/stream` (`?token=...` or `Authorization: Bearer ...` when the
   server runs with NECKHEAD_ENV=prod). Every message is binary protobuf: the server sends `ServerMessage`, the
   client sends `ClientMessage`.
3. The first server message is a `Scene` (bodies with their geoms in body frames, muscles with layer/side/sites,
   eyes, face expressions, target, physics dt, control rate, stream rate, scenario and controller names, base and
   head body indices). Then `Frame`s at the client's stream rate (default 60 Hz; `SetStreamRate` 10-120 Hz):
   body poses (xpos, xquat in Scene.bodies order, float32), tendon paths (points per muscle from MuJoCo's wrap
   points), 72 activations (uint8 = round(255 a), or float16), eye angles, face weights, target, shoulders,
   head/gaze error, head yaw/pitch, real-time factor, controller latency and state (requested, active,
   fallback, reason), paused, time scale, scenario, collapsed, `last_command_seq`, and the wagon: the base's
   translation `base_m`, `base_live` (SetBase holds it) and the base's specific force.
   Latest frame wins: a client that reads slowly gets fewer, newer frames; nothing queues; the simulation never
   waits for a client.
4. Commands (`ClientMessage` with `seq` > 0): MoveTarget (overrides the doll until ReleaseTarget or a scenario),
   SetShoulders, SetTone (muscle tone 0-1), SetBase (the wagon to x, y, z within ±0.3 m, reached smoothly) and
   ReleaseBase (back to the scenario's base path), PlayScenario (library name or scenario JSON), Pause, Resume, Reset,
   Step (while paused), SetTimeScale (0.1-2), SwitchController (a name of Scene.controllers), SetStreamRate,
   ReleaseTarget. A frame's
   `last_command_seq` is the last command applied before it. A refused command gets `Error{command_seq, field,
   message}` (e.g. field "set_shoulders.pitch_deg") and the session goes on.
5. `Notice{level, message}`: the controller was lost (the reflex alone holds the head; frames say
   `controller.fallback`) or came back, a collapse, a scenario restarting.
6. Closes: a text message -> 1003; bytes that are not a ClientMessage -> 1007; a message over the size limit ->
   1009. The session outlives its clients (until idle for NECKHEAD_SIM_IDLE_TIMEOUT_S): reconnect at will.

Frames use MuJoCo's world: x forward, y left, z up, metres; quaternions (w, x, y, z); `_deg` fields in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import numpy as np

from neckhead.biomech import names
from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import muscle_layers
from neckhead.simulation.face import EXPRESSIONS
from neckhead.simulation.wire import sim_pb2 as pb

Encoding = Literal["uint8", "float16"]
TARGET_RADIUS_M = 0.04
_WRAP_SITE = int(mujoco.mjtWrap.mjWRAP_SITE)
_WRAP_PULLEY = int(mujoco.mjtWrap.mjWRAP_PULLEY)
_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
# MuJoCo geom type -> wire GeomType (a height field has no wire type: UNSPECIFIED).
_G = mujoco.mjtGeom
_GEOM_TYPES = {
    int(_G.mjGEOM_PLANE): pb.GEOM_TYPE_PLANE,
    int(_G.mjGEOM_SPHERE): pb.GEOM_TYPE_SPHERE,
    int(_G.mjGEOM_CAPSULE): pb.GEOM_TYPE_CAPSULE,
    int(_G.mjGEOM_ELLIPSOID): pb.GEOM_TYPE_ELLIPSOID,
    int(_G.mjGEOM_CYLINDER): pb.GEOM_TYPE_CYLINDER,
    int(_G.mjGEOM_BOX): pb.GEOM_TYPE_BOX,
    _MESH: pb.GEOM_TYPE_MESH,
}


def muscle_side(name: str) -> str:
    return "left" if name.endswith("_l") else "right" if name.endswith("_r") else ""


@dataclass(frozen=True)
class ModelLayout:
    """What the encoders need of a compiled model, resolved once per session."""

    tendon_ids: np.ndarray
    eye_qpos: np.ndarray
    """qpos addresses of left yaw, left pitch, right yaw, right pitch (empty without eyes)."""
    act_adr: np.ndarray

    @staticmethod
    def of(model: NeckModel) -> ModelLayout:
        m = model.mj
        tendons = np.array([int(m.actuator_trnid[a, 0]) for a in model.muscle_ids], dtype=np.int64)
        eye_q: list[int] = []
        for joint in names.EYE_JOINTS:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if j < 0:
                eye_q = []
                break
            eye_q.append(int(m.jnt_qposadr[j]))
        return ModelLayout(tendons, np.array(eye_q, dtype=np.int64), m.actuator_actadr[model.muscle_ids].copy())


def build_scene(
    model: NeckModel,
    *,
    session_id: str,
    physics_dt_s: float,
    control_hz: float,
    stream_hz: float,
    scenarios: list[str],
    controllers: list[str],
    target_m: np.ndarray,
    meshes_url: str,
) -> pb.Scene:
    m = model.mj
    scene = pb.Scene(
        session_id=session_id,
        model_name=model.name,
        anatomy_hash=model.anatomy_hash,
        length_unit="m",
        angle_unit="deg",
        frame_convention="x forward, y left, z up; quaternions w, x, y, z",
        layers=list(names.LAYERS),
        physics_dt_s=physics_dt_s,
        control_hz=control_hz,
        stream_hz=stream_hz,
        scenarios=scenarios,
        controllers=controllers,
        base_body=model.base_body_id,
        head_body=model.head_body_id,
    )
    has_mesh = False
    for b in range(m.nbody):
        body = scene.bodies.add(
            name=m.body(b).name or ("world" if b == 0 else f"body{b}"), parent=int(m.body_parentid[b]) if b > 0 else -1
        )
        for g in np.flatnonzero(m.geom_bodyid == b):
            gtype = int(m.geom_type[g])
            has_mesh |= gtype == _MESH
            body.geoms.add(
                name=m.geom(int(g)).name,
                type=_GEOM_TYPES.get(gtype, pb.GEOM_TYPE_UNSPECIFIED),
                size=m.geom_size[g].tolist(),
                pos=m.geom_pos[g].tolist(),
                quat=m.geom_quat[g].tolist(),
                rgba=m.geom_rgba[g].tolist(),
                mesh=int(m.geom_dataid[g]) if gtype == _MESH else -1,
            )
    if has_mesh:
        scene.meshes_url = meshes_url
        for i in range(m.nmesh):  # in the scene itself: a viewer draws a third-party model from one message
            verts, faces = mesh_bytes(model, i)
            scene.meshes.add(name=m.mesh(i).name, vertices_f32=verts, faces_u32=faces)
    layer_of = muscle_layers(model)  # the anatomy table's, or a registered model's entry's (neck6d)
    for a in model.muscle_ids:
        name = m.actuator(int(a)).name
        t = int(m.actuator_trnid[a, 0])
        sites = [
            m.site(int(m.wrap_objid[w])).name
            for w in range(m.tendon_adr[t], m.tendon_adr[t] + m.tendon_num[t])
            if int(m.wrap_type[w]) == _WRAP_SITE
        ]
        scene.muscles.add(name=name, layer=layer_of.get(name, ""), side=muscle_side(name), sites=sites)
    eye_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, e) for e in names.EYES]
    if all(b >= 0 for b in eye_bodies):
        scene.eyes.bodies.extend(eye_bodies)
        if model.anatomy is not None and model.anatomy.eyes:
            eye = model.anatomy.eyes[0]
            scene.eyes.radius_m = eye.radius_m
            scene.eyes.yaw_limit_deg = max(abs(v) for v in eye.yaw_range_deg)
            scene.eyes.pitch_down_limit_deg = abs(min(eye.pitch_range_deg))
            scene.eyes.pitch_up_limit_deg = max(eye.pitch_range_deg)
    scene.face.expressions.extend(EXPRESSIONS)
    scene.target.position_m.extend(np.asarray(target_m, dtype=np.float64).tolist())
    scene.target.radius_m = TARGET_RADIUS_M
    return scene


def encode_scene(scene: pb.Scene) -> bytes:
    return pb.ServerMessage(scene=scene).SerializeToString()


def tendon_points(m: mujoco.MjModel, d: mujoco.MjData, tendon_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(points (n, 3) float32, counts per tendon) of the tendons' current paths (MuJoCo's wrap points).

    Each tendon's points are the slots `ten_wrapadr .. + ten_wrapnum` of MuJoCo's flat point list, pulleys left
    out (markers, not points); gathered for all tendons at once with one index array (a Python loop over 72
    tendons cost ~0.4 ms a frame), in tendon order, so the same points and counts as one slice per tendon."""
    xpos, objs = d.wrap_xpos.reshape(-1, 3), d.wrap_obj.reshape(-1)  # flat point list (MuJoCo: nwrap x 2 slots)
    ids = np.asarray(tendon_ids, dtype=np.int64)
    num = np.maximum(d.ten_wrapnum[ids].astype(np.int64), 0)
    adr = d.ten_wrapadr[ids].astype(np.int64)
    total = int(num.sum())
    if total == 0:
        return np.zeros((0, 3), dtype=np.float32), np.zeros(len(ids), dtype=np.uint32)
    ends = np.cumsum(num)
    # slot j of tendon k sits at adr[k] + (j - ends[k-1]): the run's start, shifted to the flat position
    slots = np.arange(total, dtype=np.int64) + np.repeat(adr - (ends - num), num)
    keep = objs[slots] != -2
    owner = np.repeat(np.arange(len(ids)), num)
    counts = np.bincount(owner[keep], minlength=len(ids)).astype(np.uint32)
    return xpos[slots[keep]].astype(np.float32), counts


def encode_activations(a: np.ndarray, encoding: Encoding) -> tuple[bytes, int]:
    clipped = np.clip(np.nan_to_num(np.asarray(a, dtype=np.float64)), 0.0, 1.0)
    if encoding == "float16":
        return clipped.astype("<f2").tobytes(), pb.ACTIVATION_ENCODING_FLOAT16
    return np.round(clipped * 255.0).astype(np.uint8).tobytes(), pb.ACTIVATION_ENCODING_UINT8


def decode_activations(data: bytes, encoding: int) -> np.ndarray:
    """The inverse of `encode_activations` (clients, tests)."""
    if encoding == pb.ACTIVATION_ENCODING_FLOAT16:
        return np.frombuffer(data, dtype="<f2").astype(np.float64)
    return np.frombuffer(data, dtype=np.uint8).astype(np.float64) / 255.0


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else 0.0


def build_frame(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    layout: ModelLayout,
    *,
    seq: int,
    sim_time_s: float,
    state: dict[str, Any],
    encoding: Encoding,
) -> bytes:
    """One Frame as ServerMessage bytes. `state`: the session's scalars (see `Session._frame_state`)."""
    frame = pb.Frame(seq=seq, sim_time_s=sim_time_s)
    frame.body_pos.extend(d.xpos.astype(np.float32).ravel().tolist())
    frame.body_quat.extend(d.xquat.astype(np.float32).ravel().tolist())
    points, counts = tendon_points(m, d, layout.tendon_ids)
    frame.tendon_points.extend(points.ravel().tolist())
    frame.tendon_point_counts.extend(counts.tolist())
    data, enc = encode_activations(d.act[layout.act_adr], encoding)
    frame.activation_encoding = enc  # type: ignore[assignment]
    frame.activations = data
    if layout.eye_qpos.size:
        frame.eye_angles_deg.extend(np.degrees(d.qpos[layout.eye_qpos]).tolist())
    frame.face_weights.extend(_finite(state["face"].get(e, 0.0)) for e in EXPRESSIONS)
    frame.target_m.extend(np.asarray(state["target_m"], dtype=np.float64).tolist())
    for key in (
        "shoulder_pitch_deg",
        "shoulder_roll_deg",
        "head_error_deg",
        "gaze_error_deg",
        "head_yaw_deg",
        "head_pitch_deg",
        "realtime_factor",
        "controller_latency_ms",
        "time_scale",
        "tone",
    ):
        setattr(frame, key, _finite(float(state[key])))
    c = state["controller"]
    frame.controller.requested, frame.controller.active = c["requested"], c["active"]
    frame.controller.fallback, frame.controller.reason, frame.controller.kind = c["fallback"], c["reason"], c["kind"]
    frame.paused = bool(state["paused"])
    frame.scenario = state["scenario"]
    frame.collapsed = bool(state["collapsed"])
    frame.collapse_reason = state["collapse_reason"]
    frame.last_command_seq = int(state["last_command_seq"])
    frame.base_m.extend(_finite(float(v)) for v in state["base_m"])
    frame.base_live = bool(state["base_live"])
    frame.specific_force_m_s2.extend(_finite(float(v)) for v in state["specific_force_m_s2"])
    return pb.ServerMessage(frame=frame).SerializeToString()


def error_message(command_seq: int, field: str, message: str) -> bytes:
    return pb.ServerMessage(error=pb.Error(command_seq=command_seq, field=field, message=message)).SerializeToString()


def notice_message(level: str, message: str) -> bytes:
    return pb.ServerMessage(notice=pb.Notice(level=level, message=message)).SerializeToString()


def mesh_bytes(model: NeckModel, i: int) -> tuple[bytes, bytes]:
    """Mesh i as MuJoCo compiled it (in its geom's frame): float32 vertices and uint32 faces, little-endian."""
    m = model.mj
    va, vn = int(m.mesh_vertadr[i]), int(m.mesh_vertnum[i])
    fa, fn = int(m.mesh_faceadr[i]), int(m.mesh_facenum[i])
    return m.mesh_vert[va : va + vn].astype("<f4").tobytes(), m.mesh_face[fa : fa + fn].astype("<u4").tobytes()


def mesh_data(model: NeckModel) -> list[dict[str, Any]]:
    """The model's meshes (index = Geom.mesh): float32 vertices and uint32 faces, little-endian, base64."""
    import base64

    m = model.mj
    out = []
    for i in range(m.nmesh):
        vn, fn = int(m.mesh_vertnum[i]), int(m.mesh_facenum[i])
        verts, faces = mesh_bytes(model, i)
        out.append(
            {
                "index": i,
                "name": m.mesh(i).name,
                "vertex_count": vn,
                "face_count": fn,
                "vertices_f32_b64": base64.b64encode(verts).decode(),
                "faces_u32_b64": base64.b64encode(faces).decode(),
            }
        )
    return out
