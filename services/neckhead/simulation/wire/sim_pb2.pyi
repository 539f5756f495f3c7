from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class GeomType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    GEOM_TYPE_UNSPECIFIED: _ClassVar[GeomType]
    GEOM_TYPE_PLANE: _ClassVar[GeomType]
    GEOM_TYPE_SPHERE: _ClassVar[GeomType]
    GEOM_TYPE_CAPSULE: _ClassVar[GeomType]
    GEOM_TYPE_ELLIPSOID: _ClassVar[GeomType]
    GEOM_TYPE_CYLINDER: _ClassVar[GeomType]
    GEOM_TYPE_BOX: _ClassVar[GeomType]
    GEOM_TYPE_MESH: _ClassVar[GeomType]

class ActivationEncoding(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ACTIVATION_ENCODING_UNSPECIFIED: _ClassVar[ActivationEncoding]
    ACTIVATION_ENCODING_UINT8: _ClassVar[ActivationEncoding]
    ACTIVATION_ENCODING_FLOAT16: _ClassVar[ActivationEncoding]
GEOM_TYPE_UNSPECIFIED: GeomType
GEOM_TYPE_PLANE: GeomType
GEOM_TYPE_SPHERE: GeomType
GEOM_TYPE_CAPSULE: GeomType
GEOM_TYPE_ELLIPSOID: GeomType
GEOM_TYPE_CYLINDER: GeomType
GEOM_TYPE_BOX: GeomType
GEOM_TYPE_MESH: GeomType
ACTIVATION_ENCODING_UNSPECIFIED: ActivationEncoding
ACTIVATION_ENCODING_UINT8: ActivationEncoding
ACTIVATION_ENCODING_FLOAT16: ActivationEncoding

class ServerMessage(_message.Message):
    __slots__ = ("scene", "frame", "error", "notice")
    SCENE_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    NOTICE_FIELD_NUMBER: _ClassVar[int]
    scene: Scene
    frame: Frame
    error: Error
    notice: Notice
    def __init__(self, scene: _Optional[_Union[Scene, _Mapping]] = ..., frame: _Optional[_Union[Frame, _Mapping]] = ..., error: _Optional[_Union[Error, _Mapping]] = ..., notice: _Optional[_Union[Notice, _Mapping]] = ...) -> None: ...

class Scene(_message.Message):
    __slots__ = ("session_id", "model_name", "anatomy_hash", "length_unit", "angle_unit", "frame_convention", "bodies", "muscles", "layers", "eyes", "face", "target", "physics_dt_s", "control_hz", "stream_hz", "scenarios", "controllers", "meshes_url", "meshes", "base_body", "head_body")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    MODEL_NAME_FIELD_NUMBER: _ClassVar[int]
    ANATOMY_HASH_FIELD_NUMBER: _ClassVar[int]
    LENGTH_UNIT_FIELD_NUMBER: _ClassVar[int]
    ANGLE_UNIT_FIELD_NUMBER: _ClassVar[int]
    FRAME_CONVENTION_FIELD_NUMBER: _ClassVar[int]
    BODIES_FIELD_NUMBER: _ClassVar[int]
    MUSCLES_FIELD_NUMBER: _ClassVar[int]
    LAYERS_FIELD_NUMBER: _ClassVar[int]
    EYES_FIELD_NUMBER: _ClassVar[int]
    FACE_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    PHYSICS_DT_S_FIELD_NUMBER: _ClassVar[int]
    CONTROL_HZ_FIELD_NUMBER: _ClassVar[int]
    STREAM_HZ_FIELD_NUMBER: _ClassVar[int]
    SCENARIOS_FIELD_NUMBER: _ClassVar[int]
    CONTROLLERS_FIELD_NUMBER: _ClassVar[int]
    MESHES_URL_FIELD_NUMBER: _ClassVar[int]
    MESHES_FIELD_NUMBER: _ClassVar[int]
    BASE_BODY_FIELD_NUMBER: _ClassVar[int]
    HEAD_BODY_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    model_name: str
    anatomy_hash: str
    length_unit: str
    angle_unit: str
    frame_convention: str
    bodies: _containers.RepeatedCompositeFieldContainer[Body]
    muscles: _containers.RepeatedCompositeFieldContainer[Muscle]
    layers: _containers.RepeatedScalarFieldContainer[str]
    eyes: EyeRig
    face: FaceRig
    target: Target
    physics_dt_s: float
    control_hz: float
    stream_hz: float
    scenarios: _containers.RepeatedScalarFieldContainer[str]
    controllers: _containers.RepeatedScalarFieldContainer[str]
    meshes_url: str
    meshes: _containers.RepeatedCompositeFieldContainer[Mesh]
    base_body: int
    head_body: int
    def __init__(self, session_id: _Optional[str] = ..., model_name: _Optional[str] = ..., anatomy_hash: _Optional[str] = ..., length_unit: _Optional[str] = ..., angle_unit: _Optional[str] = ..., frame_convention: _Optional[str] = ..., bodies: _Optional[_Iterable[_Union[Body, _Mapping]]] = ..., muscles: _Optional[_Iterable[_Union[Muscle, _Mapping]]] = ..., layers: _Optional[_Iterable[str]] = ..., eyes: _Optional[_Union[EyeRig, _Mapping]] = ..., face: _Optional[_Union[FaceRig, _Mapping]] = ..., target: _Optional[_Union[Target, _Mapping]] = ..., physics_dt_s: _Optional[float] = ..., control_hz: _Optional[float] = ..., stream_hz: _Optional[float] = ..., scenarios: _Optional[_Iterable[str]] = ..., controllers: _Optional[_Iterable[str]] = ..., meshes_url: _Optional[str] = ..., meshes: _Optional[_Iterable[_Union[Mesh, _Mapping]]] = ..., base_body: _Optional[int] = ..., head_body: _Optional[int] = ...) -> None: ...

class Body(_message.Message):
    __slots__ = ("name", "parent", "geoms")
    NAME_FIELD_NUMBER: _ClassVar[int]
    PARENT_FIELD_NUMBER: _ClassVar[int]
    GEOMS_FIELD_NUMBER: _ClassVar[int]
    name: str
    parent: int
    geoms: _containers.RepeatedCompositeFieldContainer[Geom]
    def __init__(self, name: _Optional[str] = ..., parent: _Optional[int] = ..., geoms: _Optional[_Iterable[_Union[Geom, _Mapping]]] = ...) -> None: ...

class Geom(_message.Message):
    __slots__ = ("name", "type", "size", "pos", "quat", "rgba", "mesh")
    NAME_FIELD_NUMBER: _ClassVar[int]
    TYPE_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    POS_FIELD_NUMBER: _ClassVar[int]
    QUAT_FIELD_NUMBER: _ClassVar[int]
    RGBA_FIELD_NUMBER: _ClassVar[int]
    MESH_FIELD_NUMBER: _ClassVar[int]
    name: str
    type: GeomType
    size: _containers.RepeatedScalarFieldContainer[float]
    pos: _containers.RepeatedScalarFieldContainer[float]
    quat: _containers.RepeatedScalarFieldContainer[float]
    rgba: _containers.RepeatedScalarFieldContainer[float]
    mesh: int
    def __init__(self, name: _Optional[str] = ..., type: _Optional[_Union[GeomType, str]] = ..., size: _Optional[_Iterable[float]] = ..., pos: _Optional[_Iterable[float]] = ..., quat: _Optional[_Iterable[float]] = ..., rgba: _Optional[_Iterable[float]] = ..., mesh: _Optional[int] = ...) -> None: ...

class Mesh(_message.Message):
    __slots__ = ("name", "vertices_f32", "faces_u32")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VERTICES_F32_FIELD_NUMBER: _ClassVar[int]
    FACES_U32_FIELD_NUMBER: _ClassVar[int]
    name: str
    vertices_f32: bytes
    faces_u32: bytes
    def __init__(self, name: _Optional[str] = ..., vertices_f32: _Optional[bytes] = ..., faces_u32: _Optional[bytes] = ...) -> None: ...

class Muscle(_message.Message):
    __slots__ = ("name", "layer", "side", "sites")
    NAME_FIELD_NUMBER: _ClassVar[int]
    LAYER_FIELD_NUMBER: _ClassVar[int]
    SIDE_FIELD_NUMBER: _ClassVar[int]
    SITES_FIELD_NUMBER: _ClassVar[int]
    name: str
    layer: str
    side: str
    sites: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, name: _Optional[str] = ..., layer: _Optional[str] = ..., side: _Optional[str] = ..., sites: _Optional[_Iterable[str]] = ...) -> None: ...

class EyeRig(_message.Message):
    __slots__ = ("bodies", "radius_m", "yaw_limit_deg", "pitch_down_limit_deg", "pitch_up_limit_deg")
    BODIES_FIELD_NUMBER: _ClassVar[int]
    RADIUS_M_FIELD_NUMBER: _ClassVar[int]
    YAW_LIMIT_DEG_FIELD_NUMBER: _ClassVar[int]
    PITCH_DOWN_LIMIT_DEG_FIELD_NUMBER: _ClassVar[int]
    PITCH_UP_LIMIT_DEG_FIELD_NUMBER: _ClassVar[int]
    bodies: _containers.RepeatedScalarFieldContainer[int]
    radius_m: float
    yaw_limit_deg: float
    pitch_down_limit_deg: float
    pitch_up_limit_deg: float
    def __init__(self, bodies: _Optional[_Iterable[int]] = ..., radius_m: _Optional[float] = ..., yaw_limit_deg: _Optional[float] = ..., pitch_down_limit_deg: _Optional[float] = ..., pitch_up_limit_deg: _Optional[float] = ...) -> None: ...

class FaceRig(_message.Message):
    __slots__ = ("expressions",)
    EXPRESSIONS_FIELD_NUMBER: _ClassVar[int]
    expressions: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, expressions: _Optional[_Iterable[str]] = ...) -> None: ...

class Target(_message.Message):
    __slots__ = ("position_m", "radius_m")
    POSITION_M_FIELD_NUMBER: _ClassVar[int]
    RADIUS_M_FIELD_NUMBER: _ClassVar[int]
    position_m: _containers.RepeatedScalarFieldContainer[float]
    radius_m: float
    def __init__(self, position_m: _Optional[_Iterable[float]] = ..., radius_m: _Optional[float] = ...) -> None: ...

class Frame(_message.Message):
    __slots__ = ("seq", "sim_time_s", "body_pos", "body_quat", "tendon_points", "tendon_point_counts", "activation_encoding", "activations", "eye_angles_deg", "face_weights", "target_m", "shoulder_pitch_deg", "shoulder_roll_deg", "head_error_deg", "gaze_error_deg", "head_yaw_deg", "head_pitch_deg", "realtime_factor", "controller_latency_ms", "controller", "paused", "time_scale", "scenario", "collapsed", "collapse_reason", "last_command_seq", "tone", "base_m", "base_live", "specific_force_m_s2")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    BODY_POS_FIELD_NUMBER: _ClassVar[int]
    BODY_QUAT_FIELD_NUMBER: _ClassVar[int]
    TENDON_POINTS_FIELD_NUMBER: _ClassVar[int]
    TENDON_POINT_COUNTS_FIELD_NUMBER: _ClassVar[int]
    ACTIVATION_ENCODING_FIELD_NUMBER: _ClassVar[int]
    ACTIVATIONS_FIELD_NUMBER: _ClassVar[int]
    EYE_ANGLES_DEG_FIELD_NUMBER: _ClassVar[int]
    FACE_WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    TARGET_M_FIELD_NUMBER: _ClassVar[int]
    SHOULDER_PITCH_DEG_FIELD_NUMBER: _ClassVar[int]
    SHOULDER_ROLL_DEG_FIELD_NUMBER: _ClassVar[int]
    HEAD_ERROR_DEG_FIELD_NUMBER: _ClassVar[int]
    GAZE_ERROR_DEG_FIELD_NUMBER: _ClassVar[int]
    HEAD_YAW_DEG_FIELD_NUMBER: _ClassVar[int]
    HEAD_PITCH_DEG_FIELD_NUMBER: _ClassVar[int]
    REALTIME_FACTOR_FIELD_NUMBER: _ClassVar[int]
    CONTROLLER_LATENCY_MS_FIELD_NUMBER: _ClassVar[int]
    CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    PAUSED_FIELD_NUMBER: _ClassVar[int]
    TIME_SCALE_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    COLLAPSED_FIELD_NUMBER: _ClassVar[int]
    COLLAPSE_REASON_FIELD_NUMBER: _ClassVar[int]
    LAST_COMMAND_SEQ_FIELD_NUMBER: _ClassVar[int]
    TONE_FIELD_NUMBER: _ClassVar[int]
    BASE_M_FIELD_NUMBER: _ClassVar[int]
    BASE_LIVE_FIELD_NUMBER: _ClassVar[int]
    SPECIFIC_FORCE_M_S2_FIELD_NUMBER: _ClassVar[int]
    seq: int
    sim_time_s: float
    body_pos: _containers.RepeatedScalarFieldContainer[float]
    body_quat: _containers.RepeatedScalarFieldContainer[float]
    tendon_points: _containers.RepeatedScalarFieldContainer[float]
    tendon_point_counts: _containers.RepeatedScalarFieldContainer[int]
    activation_encoding: ActivationEncoding
    activations: bytes
    eye_angles_deg: _containers.RepeatedScalarFieldContainer[float]
    face_weights: _containers.RepeatedScalarFieldContainer[float]
    target_m: _containers.RepeatedScalarFieldContainer[float]
    shoulder_pitch_deg: float
    shoulder_roll_deg: float
    head_error_deg: float
    gaze_error_deg: float
    head_yaw_deg: float
    head_pitch_deg: float
    realtime_factor: float
    controller_latency_ms: float
    controller: ControllerState
    paused: bool
    time_scale: float
    scenario: str
    collapsed: bool
    collapse_reason: str
    last_command_seq: int
    tone: float
    base_m: _containers.RepeatedScalarFieldContainer[float]
    base_live: bool
    specific_force_m_s2: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, seq: _Optional[int] = ..., sim_time_s: _Optional[float] = ..., body_pos: _Optional[_Iterable[float]] = ..., body_quat: _Optional[_Iterable[float]] = ..., tendon_points: _Optional[_Iterable[float]] = ..., tendon_point_counts: _Optional[_Iterable[int]] = ..., activation_encoding: _Optional[_Union[ActivationEncoding, str]] = ..., activations: _Optional[bytes] = ..., eye_angles_deg: _Optional[_Iterable[float]] = ..., face_weights: _Optional[_Iterable[float]] = ..., target_m: _Optional[_Iterable[float]] = ..., shoulder_pitch_deg: _Optional[float] = ..., shoulder_roll_deg: _Optional[float] = ..., head_error_deg: _Optional[float] = ..., gaze_error_deg: _Optional[float] = ..., head_yaw_deg: _Optional[float] = ..., head_pitch_deg: _Optional[float] = ..., realtime_factor: _Optional[float] = ..., controller_latency_ms: _Optional[float] = ..., controller: _Optional[_Union[ControllerState, _Mapping]] = ..., paused: _Optional[bool] = ..., time_scale: _Optional[float] = ..., scenario: _Optional[str] = ..., collapsed: _Optional[bool] = ..., collapse_reason: _Optional[str] = ..., last_command_seq: _Optional[int] = ..., tone: _Optional[float] = ..., base_m: _Optional[_Iterable[float]] = ..., base_live: _Optional[bool] = ..., specific_force_m_s2: _Optional[_Iterable[float]] = ...) -> None: ...

class ControllerState(_message.Message):
    __slots__ = ("requested", "active", "fallback", "reason", "kind")
    REQUESTED_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    requested: str
    active: str
    fallback: bool
    reason: str
    kind: str
    def __init__(self, requested: _Optional[str] = ..., active: _Optional[str] = ..., fallback: _Optional[bool] = ..., reason: _Optional[str] = ..., kind: _Optional[str] = ...) -> None: ...

class Error(_message.Message):
    __slots__ = ("command_seq", "field", "message")
    COMMAND_SEQ_FIELD_NUMBER: _ClassVar[int]
    FIELD_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    command_seq: int
    field: str
    message: str
    def __init__(self, command_seq: _Optional[int] = ..., field: _Optional[str] = ..., message: _Optional[str] = ...) -> None: ...

class Notice(_message.Message):
    __slots__ = ("level", "message")
    LEVEL_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    level: str
    message: str
    def __init__(self, level: _Optional[str] = ..., message: _Optional[str] = ...) -> None: ...

class ClientMessage(_message.Message):
    __slots__ = ("seq", "move_target", "set_shoulders", "play_scenario", "pause", "resume", "reset", "step", "set_time_scale", "switch_controller", "set_stream_rate", "release_target", "set_tone", "set_base", "release_base")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    MOVE_TARGET_FIELD_NUMBER: _ClassVar[int]
    SET_SHOULDERS_FIELD_NUMBER: _ClassVar[int]
    PLAY_SCENARIO_FIELD_NUMBER: _ClassVar[int]
    PAUSE_FIELD_NUMBER: _ClassVar[int]
    RESUME_FIELD_NUMBER: _ClassVar[int]
    RESET_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    SET_TIME_SCALE_FIELD_NUMBER: _ClassVar[int]
    SWITCH_CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    SET_STREAM_RATE_FIELD_NUMBER: _ClassVar[int]
    RELEASE_TARGET_FIELD_NUMBER: _ClassVar[int]
    SET_TONE_FIELD_NUMBER: _ClassVar[int]
    SET_BASE_FIELD_NUMBER: _ClassVar[int]
    RELEASE_BASE_FIELD_NUMBER: _ClassVar[int]
    seq: int
    move_target: MoveTarget
    set_shoulders: SetShoulders
    play_scenario: PlayScenario
    pause: Pause
    resume: Resume
    reset: Reset
    step: Step
    set_time_scale: SetTimeScale
    switch_controller: SwitchController
    set_stream_rate: SetStreamRate
    release_target: ReleaseTarget
    set_tone: SetTone
    set_base: SetBase
    release_base: ReleaseBase
    def __init__(self, seq: _Optional[int] = ..., move_target: _Optional[_Union[MoveTarget, _Mapping]] = ..., set_shoulders: _Optional[_Union[SetShoulders, _Mapping]] = ..., play_scenario: _Optional[_Union[PlayScenario, _Mapping]] = ..., pause: _Optional[_Union[Pause, _Mapping]] = ..., resume: _Optional[_Union[Resume, _Mapping]] = ..., reset: _Optional[_Union[Reset, _Mapping]] = ..., step: _Optional[_Union[Step, _Mapping]] = ..., set_time_scale: _Optional[_Union[SetTimeScale, _Mapping]] = ..., switch_controller: _Optional[_Union[SwitchController, _Mapping]] = ..., set_stream_rate: _Optional[_Union[SetStreamRate, _Mapping]] = ..., release_target: _Optional[_Union[ReleaseTarget, _Mapping]] = ..., set_tone: _Optional[_Union[SetTone, _Mapping]] = ..., set_base: _Optional[_Union[SetBase, _Mapping]] = ..., release_base: _Optional[_Union[ReleaseBase, _Mapping]] = ...) -> None: ...

class MoveTarget(_message.Message):
    __slots__ = ("position_m",)
    POSITION_M_FIELD_NUMBER: _ClassVar[int]
    position_m: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, position_m: _Optional[_Iterable[float]] = ...) -> None: ...

class ReleaseTarget(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class SetTone(_message.Message):
    __slots__ = ("tone",)
    TONE_FIELD_NUMBER: _ClassVar[int]
    tone: float
    def __init__(self, tone: _Optional[float] = ...) -> None: ...

class SetBase(_message.Message):
    __slots__ = ("position_m",)
    POSITION_M_FIELD_NUMBER: _ClassVar[int]
    position_m: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, position_m: _Optional[_Iterable[float]] = ...) -> None: ...

class ReleaseBase(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class SetShoulders(_message.Message):
    __slots__ = ("pitch_deg", "roll_deg")
    PITCH_DEG_FIELD_NUMBER: _ClassVar[int]
    ROLL_DEG_FIELD_NUMBER: _ClassVar[int]
    pitch_deg: float
    roll_deg: float
    def __init__(self, pitch_deg: _Optional[float] = ..., roll_deg: _Optional[float] = ...) -> None: ...

class PlayScenario(_message.Message):
    __slots__ = ("name", "json")
    NAME_FIELD_NUMBER: _ClassVar[int]
    JSON_FIELD_NUMBER: _ClassVar[int]
    name: str
    json: str
    def __init__(self, name: _Optional[str] = ..., json: _Optional[str] = ...) -> None: ...

class Pause(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Resume(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Reset(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Step(_message.Message):
    __slots__ = ("ticks",)
    TICKS_FIELD_NUMBER: _ClassVar[int]
    ticks: int
    def __init__(self, ticks: _Optional[int] = ...) -> None: ...

class SetTimeScale(_message.Message):
    __slots__ = ("scale",)
    SCALE_FIELD_NUMBER: _ClassVar[int]
    scale: float
    def __init__(self, scale: _Optional[float] = ...) -> None: ...

class SwitchController(_message.Message):
    __slots__ = ("controller",)
    CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    controller: str
    def __init__(self, controller: _Optional[str] = ...) -> None: ...

class SetStreamRate(_message.Message):
    __slots__ = ("hz",)
    HZ_FIELD_NUMBER: _ClassVar[int]
    hz: float
    def __init__(self, hz: _Optional[float] = ...) -> None: ...
