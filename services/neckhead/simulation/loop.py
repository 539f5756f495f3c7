"""The online control loop (paper §2, Fig. 3): gaze tracking of a moving target on a moving shoulder base.

Every control tick (e.g. 100 Hz):
  1. the target's egocentric error (θe, φe) is read in the head frame and clamped to the look-ahead bound;
  2. the desired head direction is the current one turned by that clamped error; relative to the shoulder base
     (whose orientation the body senses) it gives, through the IK, the desired pose and its muscle lengths;
  3. the voluntary controller maps its observation (the network's inputs) to 72 activations.
Every physics step (e.g. 1 ms) the stretch reflex adds its length/velocity term against the desired lengths,
MuJoCo steps with activation dynamics on, and the eyes (`neckhead.simulation.gaze`: saccades, pursuit, the VOR
from the skull's gyro) follow the target. The muscle tone τ (the
scenario's `tone.keys`, or a live command) goes into the static optimum of the desired pose (the oracle's answer
and the starting activations; `neckhead.biomech.tone`) and into the observation, for networks that take it.

The shoulder base is driven along the scenario's path (`neckhead.biomech.base_drive`: the loop simulates the
model's driven-base variant, so the wagon's accelerations reach the neck through the dynamics). The body senses
the base's motion through an accelerometer at its pivot: the specific force averaged over a tick, as effective
gravity g − a in the base frame (in g), is the `state` network's gravity input and the load the oracle holds.

A run stops early, reported as collapsed with its time and reason, when the state turns non-finite, a neck joint
sits at its limit for over `collapse_joint_limit_s`, or the head error exceeds `collapse_head_error_deg` for over
`collapse_head_error_s` (docs/architecture.md §4). Nothing here knows about networks: controllers implement
`VoluntaryController` (the ONNX and inference-API ones live in `neckhead.control`).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol

import mujoco
import numpy as np

from neckhead.biomech.base_drive import BaseDrive
from neckhead.biomech.frames import angle_between, direction, direction_angles, rotation_angle
from neckhead.biomech.ik import PoseRangeError
from neckhead.biomech.model import JNT_BALL, NeckModel
from neckhead.biomech.reflex import ReflexGains, StretchReflex
from neckhead.biomech.statics import StaticOptimizer, StaticProblem, gravity_load
from neckhead.biomech.tone import check_tone
from neckhead.simulation.face import EXPRESSIONS, FaceExpression
from neckhead.simulation.gaze import Eyes, clamp_error, egocentric_error
from neckhead.simulation.oculomotor import OculomotorSettings
from neckhead.simulation.scenario import Scenario

_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)

Setpoint = Literal["sensed", "level"]
HeadEye = Literal["align", "coordinate"]


@dataclass(frozen=True)
class LoopSettings:
    """Loop timing, reflex gains, look-ahead bound and collapse rules (docs/architecture.md §5: kp 50, kd 2, 10°, 100
    Hz)."""

    physics_dt_s: float = 0.001
    control_hz: float = 100.0
    kp: float = 50.0
    kd: float = 2.0
    look_ahead_deg: float = 10.0
    saccade_latency_s: float = 0.2
    """The eyes (`neckhead.simulation.oculomotor`, docs/closed-loop.md "Eyes"): reaction time of a saccade."""
    pursuit_latency_s: float = 0.1
    pursuit_gain: float = 0.9
    """Smooth pursuit's gain up to pursuit_linear_deg_s of target speed; beyond, it saturates (catch-up saccades)."""
    pursuit_linear_deg_s: float = 30.0
    vor_gain: float = 1.0
    """The vestibulo-ocular reflex, driven by the skull's gyro."""
    vor_latency_s: float = 0.008
    head_eye: HeadEye = "align"
    """"align": the desired head direction turns toward the target however small the gaze shift (the paper's
    behaviour, what the training pairs and the head-error metric assume). "coordinate": head-eye coordination as in
    humans (Guitton & Volle 1987; Freedman & Sparks 1997): the eyes make small gaze shifts alone and the head takes
    only what lies beyond eye_comfort_deg, so the head's share grows with the shift's amplitude and the head ends
    up to eye_comfort_deg off the target (the eyes make up the rest)."""
    eye_comfort_deg: float = 20.0
    head_range_deg: float = 50.0
    """Desired head directions relative to the base are kept within this (the training grid's range)."""
    setpoint: Setpoint = "sensed"
    """"sensed": the desired head direction (the current one turned by the clamped egocentric error) is taken
    relative to the sensed shoulder base. "level", the 2006 system's assumption: a desired head orientation moves
    toward the target's direction (seen from the eyes, at most look_ahead_deg per tick, like that system's slerped
    trajectory) and is used as if the shoulders were level, so a tilt of the base becomes an error of the head."""
    collapse_head_error_deg: float = 45.0
    collapse_head_error_s: float = 2.0
    collapse_joint_limit_s: float = 1.0
    joint_limit_margin_deg: float = 0.25

    def __post_init__(self) -> None:
        numbers = {k: v for k, v in asdict(self).items() if k not in ("setpoint", "head_eye")}
        for name, value in numbers.items():
            if not (isinstance(value, int | float) and math.isfinite(value)) or value < 0:
                raise ValueError(f"loop setting {name} must be a finite number >= 0, got {value!r}")
        if not 0.0002 <= self.physics_dt_s <= 0.005:
            raise ValueError(f"physics_dt_s must be in [0.0002, 0.005] s, got {self.physics_dt_s}")
        if not 1.0 <= self.control_hz <= 1.0 / self.physics_dt_s:
            raise ValueError(f"control_hz must be in [1, 1/physics_dt_s], got {self.control_hz}")
        if not 0.0 < self.look_ahead_deg <= 40.0:
            raise ValueError(f"look_ahead_deg must be in (0, 40], got {self.look_ahead_deg}")
        if not 0.0 < self.head_range_deg <= 90.0:
            raise ValueError(f"head_range_deg must be in (0, 90], got {self.head_range_deg}")
        if self.setpoint not in ("sensed", "level"):
            raise ValueError(f"setpoint must be 'sensed' or 'level', got {self.setpoint!r}")
        if self.head_eye not in ("align", "coordinate"):
            raise ValueError(f"head_eye must be 'align' or 'coordinate', got {self.head_eye!r}")
        if not self.eye_comfort_deg < 45.0:
            raise ValueError(f"eye_comfort_deg must be in [0, 45), got {self.eye_comfort_deg}")
        self.oculomotor()  # its own checks

    def oculomotor(self) -> OculomotorSettings:
        """The eyes' settings: these fields over the oculomotor model's defaults."""
        d = OculomotorSettings
        return OculomotorSettings(
            saccade_latency_s=self.saccade_latency_s,
            saccade_corrective_latency_s=min(d.saccade_corrective_latency_s, self.saccade_latency_s),
            saccade_dead_time_s=min(d.saccade_dead_time_s, self.saccade_latency_s),
            pursuit_latency_s=self.pursuit_latency_s,
            pursuit_gain=self.pursuit_gain,
            pursuit_linear_deg_s=self.pursuit_linear_deg_s,
            pursuit_max_deg_s=max(d.pursuit_max_deg_s, 1.1 * self.pursuit_gain * self.pursuit_linear_deg_s),
            vor_gain=self.vor_gain,
            vor_latency_s=self.vor_latency_s,
        )

    @property
    def steps_per_tick(self) -> int:
        return max(1, round(1.0 / (self.control_hz * self.physics_dt_s)))

    @property
    def gains(self) -> ReflexGains:
        return ReflexGains(self.kp, self.kd)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Observation:
    """What a voluntary controller may use at a control tick (all angles in radians, relative to the base)."""

    t_s: float
    ego_error_rad: np.ndarray
    """(θe, φe) of the target in the head frame, clamped to the look-ahead bound (the paper's input)."""
    activations: np.ndarray
    """The muscles' current activation state (MuJoCo `act`), the paper's other input."""
    head_yaw_rad: float
    head_pitch_rad: float
    gravity_base: np.ndarray
    """Sensed effective gravity g − a in the shoulder base's frame, in g (the vestibular sense: the base
    accelerometer's specific force over the last tick, negated and divided by |g|); a unit vector at rest."""
    desired_yaw_rad: float
    desired_pitch_rad: float
    desired_forward_world: np.ndarray
    """Desired head direction in the world: relative to a level base, what the 2006 system takes as its input."""
    shoulder_pitch_rad: float
    shoulder_roll_rad: float
    desired_lengths: np.ndarray
    """Muscle lengths of the desired pose: the reflex setpoint."""
    tone: float = 0.0
    """Muscle tone τ ∈ [0, 1] asked for at this tick (`neckhead.biomech.tone`)."""
    _optimum: Callable[[], np.ndarray] = field(repr=False, default=lambda: np.zeros(0))

    def static_optimum(self) -> np.ndarray:
        """The minimum-||a − τā||² activations that hold the desired pose at the sensed tilt and this tick's tone
        (the oracle; cached)."""
        return self._optimum()


class VoluntaryController(Protocol):
    """The high-level controller: observation -> 72 voluntary activations, once per control tick."""

    name: str

    def reset(self) -> None: ...

    def activations(self, obs: Observation) -> np.ndarray: ...

    def describe(self) -> dict[str, Any]: ...


def asks_static_optimum(controller: object) -> bool:
    """Whether a controller reads `Observation.static_optimum` every tick (an optional `asks_static_optimum`
    attribute, False when absent): the loop then builds the desired pose's whole statics problem at once."""
    return bool(getattr(controller, "asks_static_optimum", False))


class OracleController:
    """The static optimum of the desired pose each tick: the floor any learned controller can reach."""

    name = "oracle"
    asks_static_optimum = True

    def reset(self) -> None:
        pass

    def activations(self, obs: Observation) -> np.ndarray:
        return obs.static_optimum()

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kind": "oracle"}


class ReflexOnlyController:
    """No voluntary drive: the stretch reflex alone holds and moves the head."""

    name = "reflex_only"

    def __init__(self, n_muscles: int) -> None:
        self._zeros = np.zeros(n_muscles)

    def reset(self) -> None:
        pass

    def activations(self, obs: Observation) -> np.ndarray:
        return self._zeros

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kind": "reflex_only"}


class World:
    """The scripted world (a scenario's doll and wagon paths) with optional live overrides of either.

    `version` counts attribute assignments (a command, a new blend, a settled one): the loop reuses what it read of
    the world at a time only while the version is unchanged. Overrides are replaced, never changed in place."""

    version: int = 0

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.target_override_m: np.ndarray | None = None
        self.shoulders_override_rad: tuple[float, float] | None = None
        self.tone_override: float | None = None
        self.base_override_m: np.ndarray | None = None

    def __setattr__(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)
        object.__setattr__(self, "version", self.version + 1)

    def command_target(self, position_m: np.ndarray | None) -> None:
        """Move the doll to a live position (None: back to the scripted path)."""
        self.target_override_m = None if position_m is None else np.asarray(position_m, dtype=np.float64).copy()

    def command_shoulders(self, pitch_rad: float | None, roll_rad: float | None = 0.0) -> None:
        self.shoulders_override_rad = None if pitch_rad is None else (float(pitch_rad), float(roll_rad or 0.0))

    def command_tone(self, tone: float | None) -> None:
        """Set a live muscle tone in [0, 1] (None: back to the scenario's tone path)."""
        self.tone_override = None if tone is None else check_tone(tone)

    def tone(self, t_s: float) -> float:
        return self.tone_override if self.tone_override is not None else self.scenario.tone(t_s)

    def command_base(self, position_m: np.ndarray | None) -> None:
        """Move the wagon (the base's translation) to a live position (None: back to the scripted path)."""
        self.base_override_m = None if position_m is None else np.asarray(position_m, dtype=np.float64).copy()

    def target_m(self, t_s: float) -> np.ndarray:
        return self.target_override_m if self.target_override_m is not None else self.scenario.target_m(t_s)

    def base_poses(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 5) the base's joint path at many times: x, y, z (m), pitch, roll (rad), as `names.BASE_JOINTS`."""
        if self.base_override_m is not None:
            translation = np.broadcast_to(self.base_override_m, (len(t_s), 3))
        else:
            translation = self.scenario.base_path_m(t_s)
        return np.column_stack([translation, self.shoulders_path_rad(t_s)])

    def shoulders_rad(self, t_s: float) -> tuple[float, float]:
        if self.shoulders_override_rad is not None:
            return self.shoulders_override_rad
        return self.scenario.shoulders_rad(t_s)

    def target_path_m(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) targets at many times at once (one interpolation per control tick, not per physics step)."""
        if self.target_override_m is not None:
            return np.broadcast_to(self.target_override_m, (len(t_s), 3))
        return self.scenario.target_path_m(t_s)

    def shoulders_path_rad(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 2) shoulder pitch and roll at many times at once."""
        if self.shoulders_override_rad is not None:
            return np.broadcast_to(np.asarray(self.shoulders_override_rad), (len(t_s), 2))
        return self.scenario.shoulders_path_rad(t_s)


@dataclass
class TickState:
    """The state after one control tick (what metrics, plots and the streaming service read)."""

    t_s: float
    head_error_deg: float
    gaze_error_deg: float
    saccade: bool
    ego_error_deg: tuple[float, float]
    head_yaw_world_deg: float
    head_pitch_world_deg: float
    shoulder_pitch_deg: float
    shoulder_roll_deg: float
    target_m: np.ndarray
    face: dict[str, float]
    collapsed: bool = False
    collapse_reason: str = ""
    activations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """The muscles' activation state (MuJoCo `act`) after the tick, in the model's muscle order."""
    target_base_deg: tuple[float, float] = (math.nan, math.nan)
    """The doll's yaw and pitch seen from the eyes, in the shoulder base's frame (what the recording keeps)."""
    tone: float = 0.0
    """The muscle tone at the end of the tick."""
    base_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The shoulder base's translation (the wagon) at the end of the tick, world frame."""
    base_error_m: float = 0.0
    """Largest distance of the base from its path at any physics step of the tick."""
    base_error_deg: float = 0.0
    """Largest angle between the base's orientation and its path's at any physics step of the tick."""
    specific_force_world: tuple[float, float, float] = (0.0, 0.0, 9.81)
    """The base accelerometer's specific force a − g averaged over the tick, in the world frame (m/s²)."""


@dataclass
class Rollout:
    """A whole run, one row per control tick; `inputs`/`labels` only when labelling (DAgger)."""

    scenario: str
    settings: LoopSettings
    controller: dict[str, Any]
    t_s: np.ndarray
    head_error_deg: np.ndarray
    gaze_error_deg: np.ndarray
    saccade: np.ndarray
    shoulder_deg: np.ndarray
    """(n, 2) pitch, roll."""
    head_world_deg: np.ndarray
    """(n, 2) head yaw, pitch in the world."""
    ego_error_deg: np.ndarray
    face: np.ndarray
    """(n, len(EXPRESSIONS)) blend weights."""
    activations: np.ndarray
    """(n, n_muscles) activation state after each tick."""
    target_base_deg: np.ndarray
    """(n, 2) the doll's yaw, pitch from the eyes in the shoulder base's frame."""
    base_m: np.ndarray
    """(n, 3) the base's translation after each tick."""
    base_error: np.ndarray
    """(n, 2) the base's largest tracking error within each tick: distance (m), angle (deg)."""
    specific_force_world: np.ndarray
    """(n, 3) the base accelerometer's specific force a − g over each tick, world frame (m/s²)."""
    collapsed: bool
    collapse_time_s: float | None
    collapse_reason: str
    wall_s: float
    sim_s: float
    observations: list[Observation] = field(default_factory=list, repr=False)
    labels: np.ndarray | None = None


class ClosedLoop:
    """One model, one controller, one world: reset, then tick (or run a whole scenario)."""

    def __init__(self, model: NeckModel, controller: VoluntaryController, settings: LoopSettings | None = None) -> None:
        model = model.driven_base()  # the base on joints, so that the wagon's accelerations reach the neck
        self.model = model
        self.controller = controller
        self.settings = settings or LoopSettings()
        self.mj = copy.deepcopy(model.mj)  # a private copy: the loop's time step must not leak into the shared model
        self.mj.opt.timestep = self.settings.physics_dt_s
        self.data = mujoco.MjData(self.mj)
        self.drive = BaseDrive(model, self.mj, self.settings.physics_dt_s)
        self._accel_rows = np.zeros((self.settings.steps_per_tick, 3))
        self._base_rows = np.zeros((self.settings.steps_per_tick, len(self.drive.qadr)))
        self._base_contiguous = isinstance(self.drive.q_index, slice)
        self._sensed = np.zeros(3)
        self._base_error = (0.0, 0.0)
        self.optimizer = StaticOptimizer(model)
        self.reflex = StretchReflex(model, self.settings.gains)
        self.eyes = Eyes(model, self.settings.oculomotor(), self.settings.physics_dt_s)
        self.face = FaceExpression()
        self.world: World | None = None
        self._bound_rad = math.radians(self.settings.look_ahead_deg)
        self._range_rad = math.radians(self.settings.head_range_deg)
        if model.anatomy is not None:
            hr = model.anatomy.head_range
            self._yaw_lim = min(self._range_rad, math.radians(hr.yaw_deg))
            self._pitch_lo = -min(self._range_rad, math.radians(hr.pitch_down_deg))
            self._pitch_hi = min(self._range_rad, math.radians(hr.pitch_up_deg))
        else:
            self._yaw_lim, self._pitch_lo, self._pitch_hi = self._range_rad, -self._range_rad, self._range_rad
        d = mujoco.MjData(self.mj)
        mujoco.mj_kinematics(self.mj, d)
        self._base_rot0 = d.xmat[model.base_body_id].reshape(3, 3).copy()
        m = self.mj
        self._limit_joints = [
            (int(m.jnt_qposadr[j]), float(m.jnt_range[j, 1]))
            for j in model.chain_joint_ids
            if m.jnt_limited[j] and m.jnt_type[j] == JNT_BALL
        ]
        self._margin_rad = math.radians(self.settings.joint_limit_margin_deg)
        self._act_adr = m.actuator_actadr[model.muscle_ids]
        self.t_s = 0.0
        self._over_error_s = 0.0
        self._at_limit_s = 0.0
        self._last_qpos_d: np.ndarray | None = None
        self._level_desired: tuple[float, float] | None = None
        self._world_memo: tuple[World, int, float, np.ndarray, tuple[float, float], float] | None = None
        self.eager_statics: bool | None = None
        """Whether `observe` builds the desired pose's whole statics problem at once. None: when the loop's own
        controller asks for the static optimum every tick (`asks_static_optimum`: the oracle), or a run labels
        its states.
        Otherwise it computes only the pose's muscle lengths (the reflex setpoint) and the rest of the balance
        waits for `Observation.static_optimum`, which a network or the reflex alone never asks (about 0.15 ms of
        a tick). The same floats either way; a session whose controller sits outside the loop sets this."""
        self._labelling = False
        self.step_hook: Callable[[mujoco.MjData, float], None] | None = None
        """Called after every physics step with the data and its time (e.g. `bench tone` pushes the skull and
        samples the head there); None in normal runs."""

    # --- frames ---
    def base_frame(self) -> np.ndarray:
        """The shoulder base's anatomical frame in the world (identity when level)."""
        out: np.ndarray = self.data.xmat[self.model.base_body_id].reshape(3, 3) @ self._base_rot0.T
        return out

    def _world_at(self, t_s: float) -> tuple[np.ndarray, tuple[float, float], float]:
        """The doll, the shoulders' tilt and the tone at t_s, read once: a tick's end and the next observation are
        the same time, so the second reads the first's unless the world changed in between (its `version`)."""
        world = self.world
        assert world is not None, "call reset() first"
        memo = self._world_memo
        if memo is not None and memo[0] is world and memo[1] == world.version and memo[2] == t_s:
            return memo[3], memo[4], memo[5]
        target, tilt, tone = world.target_m(t_s), world.shoulders_rad(t_s), world.tone(t_s)
        self._world_memo = (world, world.version, t_s, target, tilt, tone)
        return target, tilt, tone

    def _clamp_range(self, yaw: float, pitch: float) -> tuple[float, float]:
        return min(max(yaw, -self._yaw_lim), self._yaw_lim), min(max(pitch, self._pitch_lo), self._pitch_hi)

    def _pose_qpos(self, yaw: float, pitch: float) -> np.ndarray:
        """IK of a head direction relative to the base (the last good pose if IK refuses)."""
        try:
            qpos = self.optimizer.pose_qpos(yaw, pitch)
            self._last_qpos_d = qpos
        except PoseRangeError:
            if self._last_qpos_d is None:
                raise
            qpos = self._last_qpos_d
        return qpos

    def _problem(self, qpos: np.ndarray, gravity_base: np.ndarray | None) -> StaticProblem:
        """The moment balance of a pose under the sensed effective gravity (None: 1 g on level shoulders, what the
        2006 system assumed)."""
        if gravity_base is None:
            return self.optimizer.problem(qpos, 0.0, 0.0)
        return self.optimizer.problem_under(qpos, gravity_base)

    def _pose_lengths(self, qpos: np.ndarray, gravity_base: np.ndarray | None) -> np.ndarray:
        """The pose's muscle lengths as `_problem` gives them, without the rest of the balance (the base tilted as
        the load)."""
        pitch, roll = (0.0, 0.0) if gravity_base is None else gravity_load(gravity_base)[:2]
        return self.optimizer.pose_lengths(qpos, pitch, roll)

    # --- run ---
    def reset(self, world: World) -> TickState:
        """Start facing the target's initial direction, holding it with its static optimum, eyes on target."""
        m, d, model = self.mj, self.data, self.model
        self.world = world
        self.t_s = 0.0
        self._over_error_s = 0.0
        self._at_limit_s = 0.0
        self._last_qpos_d = None
        self._level_desired = None
        self._world_memo = None
        mujoco.mj_resetData(m, d)
        target, tilt, tone = self._world_at(0.0)
        pose0 = world.base_poses(np.zeros(1))[0]
        d.qpos[self.drive.qadr] = pose0
        mujoco.mj_kinematics(m, d)
        base = self.base_frame()
        yaw, pitch = self._clamp_range(*direction_angles(base.T @ (target - self.eyes.eye_point(d))))
        qpos = self.optimizer.pose_qpos(yaw, pitch)
        prob = self.optimizer.problem(qpos, *tilt)
        act, _res, _ok, _it = self.optimizer.solve_problem(prob, tone)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        d.act[self._act_adr] = act
        d.ctrl[model.muscle_ids] = act
        self.reflex.set_target(act, prob.muscle_lengths)
        d.qpos[self.drive.qadr] = pose0
        mujoco.mj_kinematics(m, d)
        self.eyes.aim_at(d, target)
        self.drive.hold(d, pose0)
        self._sensed = self.drive.specific_force_base(d)
        self._base_error = (0.0, 0.0)
        self.controller.reset()
        self.face.reset()
        return self._state(target, tilt, tone, (0.0, 0.0), saccade=False)

    def observe(self) -> Observation:
        """Steps 1–2 of a tick: the observation, with the desired pose's muscle lengths and static optimum."""
        assert self.world is not None, "call reset() first"
        d = self.data
        t = self.t_s
        target, tilt, tone = self._world_at(t)
        head = self.eyes.head_frame(d)
        base = self.base_frame()
        ego = self._head_share(*egocentric_error(head, self.eyes.eye_point(d), target))
        theta, phi = clamp_error(*ego, self._bound_rad)
        desired_world = head @ direction(theta, phi)
        gravity_base = self._sensed / -self.drive.gravity_m_s2
        load: np.ndarray | None = gravity_base
        if self.settings.setpoint == "sensed":
            yaw_d, pitch_d = self._clamp_range(*direction_angles(base.T @ desired_world))
        else:
            yaw_d, pitch_d = self._advance_level_desired(target)
            desired_world = direction(yaw_d, pitch_d)
            load = None
        qpos_d = self._pose_qpos(yaw_d, pitch_d)
        eager = self.eager_statics if self.eager_statics is not None else asks_static_optimum(self.controller)
        if eager or self._labelling:
            prob = self._problem(qpos_d, load)
            lengths = prob.muscle_lengths
            problems = [prob]
        else:
            lengths = self._pose_lengths(qpos_d, load)
            problems = []
        head_yaw, head_pitch = direction_angles(base.T @ head[:, 0])
        cache: list[np.ndarray] = []

        def optimum() -> np.ndarray:
            if not cache:
                if not problems:
                    problems.append(self._problem(qpos_d, load))
                cache.append(self.optimizer.solve_problem(problems[0], tone)[0])
            return cache[0]

        obs = Observation(
            t_s=t,
            ego_error_rad=np.array([theta, phi]),
            activations=d.act[self._act_adr].copy(),
            head_yaw_rad=head_yaw,
            head_pitch_rad=head_pitch,
            gravity_base=gravity_base,
            desired_yaw_rad=yaw_d,
            desired_pitch_rad=pitch_d,
            desired_forward_world=desired_world,
            shoulder_pitch_rad=tilt[0],
            shoulder_roll_rad=tilt[1],
            desired_lengths=lengths,
            tone=tone,
            _optimum=optimum,
        )
        return obs

    def _head_share(self, theta: float, phi: float) -> tuple[float, float]:
        """The part of the target's eccentricity the head should take: all of it ("align"), or with head-eye
        coordination only what lies beyond the eyes' comfortable range (the eyes keep the rest)."""
        if self.settings.head_eye == "align":
            return theta, phi
        ecc = math.hypot(theta, phi)
        comfort = math.radians(self.settings.eye_comfort_deg)
        if ecc <= comfort:
            return 0.0, 0.0
        scale = (ecc - comfort) / ecc
        return theta * scale, phi * scale

    def _advance_level_desired(self, target: np.ndarray) -> tuple[float, float]:
        """The "level" setpoint: move the desired orientation toward the target by at most the look-ahead bound."""
        yaw_t, pitch_t = direction_angles(target - self.eyes.eye_point(self.data))
        if self._level_desired is None:
            self._level_desired = (yaw_t, pitch_t)
        yaw, pitch = self._level_desired
        step_yaw, step_pitch = clamp_error(yaw_t - yaw, pitch_t - pitch, self._bound_rad)
        self._level_desired = self._clamp_range(yaw + step_yaw, pitch + step_pitch)
        return self._level_desired

    def tick(self, obs: Observation | None = None, voluntary: np.ndarray | None = None) -> TickState:
        """One control tick (from `obs` if already observed); `voluntary` overrides the controller."""
        assert self.world is not None, "call reset() first"
        m, d, model, s = self.mj, self.data, self.model, self.settings
        obs = self.observe() if obs is None else obs
        a_vol = self.controller.activations(obs) if voluntary is None else voluntary
        a_vol = np.asarray(a_vol, dtype=np.float64)
        if a_vol.shape != (model.n_muscles,) or not np.all(np.isfinite(a_vol)):
            return self._collapse(f"controller returned invalid activations (shape {a_vol.shape})")
        self.reflex.set_target(np.clip(a_vol, 0.0, 1.0), obs.desired_lengths)
        saccade = False
        n = s.steps_per_tick
        step_times = self.t_s + s.physics_dt_s * np.arange(n + 1)
        poses = self.world.base_poses(self.t_s + s.physics_dt_s * np.arange(-1, n + 2))  # one step either side
        targets = self.world.target_path_m(step_times[1:])
        drive, reflex, eyes, hook = self.drive, self.reflex, self.eyes, self.step_hook
        drive.plan(poses[: n + 2])  # the path's feed-forward and reference velocity for the whole tick at once
        # per step only what must be: MuJoCo, the base force, the reflex, the eyes; the accelerometer and the base's
        # pose are recorded into preallocated rows and reduced after the tick (the same sums and maxima)
        accel, base_q = self._accel_rows, self._base_rows
        accel_now, base_now = d.sensordata[drive.accel_adr : drive.accel_adr + 3], d.qpos[drive.q_index]
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        for k in range(n):
            step1(m, d)
            drive.apply_planned(d, k)
            reflex.apply(d)
            step2(m, d)
            accel[k] = accel_now
            base_q[k] = base_now if self._base_contiguous else d.qpos[drive.qadr]
            saccade = eyes.track(d, targets[k]) or saccade
            if hook is not None:
                hook(d, float(step_times[k + 1]))
        self.t_s = float(step_times[-1])
        self._sensed = accel.sum(axis=0) / n  # row by row, as the running sum was
        self._base_error = self._tracking_error(base_q, poses[2 : n + 2])
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.act))):
            return self._collapse("non-finite state")
        if d.warning[_BAD_QACC].number > 0:  # MuJoCo resets a diverged simulation to qpos0 by itself: report it
            return self._collapse("the simulation diverged (MuJoCo reset it after a non-finite acceleration)")
        mujoco.mj_kinematics(m, d)
        dt_tick = s.steps_per_tick * s.physics_dt_s
        target, tilt, tone = self._world_at(self.t_s)
        state = self._state(
            target, tilt, tone, (math.degrees(obs.ego_error_rad[0]), math.degrees(obs.ego_error_rad[1])), saccade
        )
        self._over_error_s = self._over_error_s + dt_tick if state.head_error_deg > s.collapse_head_error_deg else 0.0
        self._at_limit_s = self._at_limit_s + dt_tick if self._joint_at_limit() else 0.0
        if self._over_error_s > s.collapse_head_error_s:
            state.collapsed, state.collapse_reason = (
                True,
                (f"head error over {s.collapse_head_error_deg:g} deg for over {s.collapse_head_error_s:g} s"),
            )
        elif self._at_limit_s > s.collapse_joint_limit_s:
            state.collapsed, state.collapse_reason = (
                True,
                (f"a neck joint at its limit for over {s.collapse_joint_limit_s:g} s"),
            )
        return state

    @staticmethod
    def _tracking_error(base_q: np.ndarray, path: np.ndarray) -> tuple[float, float]:
        """The base's largest distance (m) and angle (deg) from its path over a tick's steps (rows: x, y, z, pitch,
        roll), after the tick: the same floats as computed per step before (`x ** 2` is C's pow, not x·x)."""
        err_m = err_rad = 0.0
        for x, y, z, pitch, roll in (base_q - path).tolist():
            err_m = max(err_m, math.sqrt(x**2 + y**2 + z**2))
            err_rad = max(err_rad, math.hypot(pitch, roll))
        return err_m, math.degrees(err_rad)

    def _base_translation(self) -> tuple[float, float, float]:
        x, y, z = (float(self.data.qpos[a]) for a in self.drive.qadr[:3])
        return x, y, z

    def _joint_at_limit(self) -> bool:
        q = self.data.qpos
        return any(rotation_angle(q[adr : adr + 4]) >= limit - self._margin_rad for adr, limit in self._limit_joints)

    def _collapse(self, reason: str) -> TickState:
        nan = float("nan")
        return TickState(
            self.t_s,
            nan,
            nan,
            False,
            (nan, nan),
            nan,
            nan,
            nan,
            nan,
            np.full(3, nan),
            dict.fromkeys(EXPRESSIONS, nan),
            collapsed=True,
            collapse_reason=reason,
        )

    def _state(
        self,
        target: np.ndarray,
        tilt: tuple[float, float],
        tone: float,
        ego_deg: tuple[float, float],
        saccade: bool,
    ) -> TickState:
        d = self.data
        head = self.eyes.head_frame(d)
        eye = self.eyes.eye_point(d)
        base = self.base_frame()
        head_err = math.degrees(angle_between(head[:, 0], target - eye))
        gaze_err = math.degrees(self.eyes.gaze_error_rad(d, target))
        yaw_w, pitch_w = direction_angles(head[:, 0])
        yaw_t, pitch_t = direction_angles(base.T @ (target - eye))
        face = self.face.update(self.t_s, target, eye)
        return TickState(
            t_s=self.t_s,
            head_error_deg=head_err,
            gaze_error_deg=gaze_err,
            saccade=saccade,
            ego_error_deg=ego_deg,
            head_yaw_world_deg=math.degrees(yaw_w),
            head_pitch_world_deg=math.degrees(pitch_w),
            shoulder_pitch_deg=math.degrees(tilt[0]),
            shoulder_roll_deg=math.degrees(tilt[1]),
            target_m=np.array(target, dtype=np.float64),
            face=face,
            activations=d.act[self._act_adr].copy(),
            target_base_deg=(math.degrees(yaw_t), math.degrees(pitch_t)),
            tone=tone,
            base_m=self._base_translation(),
            base_error_m=self._base_error[0],
            base_error_deg=self._base_error[1],
            specific_force_world=tuple(float(v) for v in base @ self._sensed),  # type: ignore[arg-type]
        )

    def run(
        self,
        scenario: Scenario,
        *,
        label: bool = False,
        until_s: float | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> Rollout:
        """Run a scenario (to its end or `until_s`); with `label`, record each tick's observation and its static
        optimum (DAgger)."""
        states: list[TickState] = [self.reset(World(scenario))]
        observations: list[Observation] = []
        labels: list[np.ndarray] = []
        end_s = scenario.duration_s if until_s is None else min(until_s, scenario.duration_s)
        n_ticks = round(end_s * self.settings.control_hz)
        collapsed, collapse_time, reason = False, None, ""
        t0 = time.perf_counter()
        self._labelling = label
        try:
            for k in range(n_ticks):
                obs = self.observe()
                if label:
                    observations.append(obs)
                    labels.append(obs.static_optimum())
                state = self.tick(obs)
                if state.collapsed:
                    collapsed, collapse_time, reason = True, state.t_s, state.collapse_reason
                    if math.isfinite(state.head_error_deg):
                        states.append(state)
                    break
                states.append(state)
                if progress is not None and k % 100 == 0:
                    progress(self.t_s)
        finally:
            self._labelling = False
        wall = time.perf_counter() - t0
        return _rollout(
            scenario.name,
            self.settings,
            self.controller.describe(),
            states,
            collapsed,
            collapse_time,
            reason,
            wall,
            self.t_s,
            observations,
            labels,
        )


def _rollout(
    name: str,
    settings: LoopSettings,
    controller: dict[str, Any],
    states: list[TickState],
    collapsed: bool,
    collapse_time: float | None,
    reason: str,
    wall: float,
    sim: float,
    observations: list[Observation],
    labels: list[np.ndarray],
) -> Rollout:
    return Rollout(
        scenario=name,
        settings=settings,
        controller=controller,
        t_s=np.array([s.t_s for s in states]),
        head_error_deg=np.array([s.head_error_deg for s in states]),
        gaze_error_deg=np.array([s.gaze_error_deg for s in states]),
        saccade=np.array([s.saccade for s in states], dtype=bool),
        shoulder_deg=np.array([[s.shoulder_pitch_deg, s.shoulder_roll_deg] for s in states]).reshape(-1, 2),
        head_world_deg=np.array([[s.head_yaw_world_deg, s.head_pitch_world_deg] for s in states]).reshape(-1, 2),
        ego_error_deg=np.array([s.ego_error_deg for s in states]).reshape(-1, 2),
        face=np.array([[s.face[e] for e in EXPRESSIONS] for s in states]).reshape(-1, len(EXPRESSIONS)),
        activations=np.array([s.activations for s in states]).reshape(len(states), -1),
        target_base_deg=np.array([s.target_base_deg for s in states]).reshape(-1, 2),
        base_m=np.array([s.base_m for s in states]).reshape(-1, 3),
        base_error=np.array([[s.base_error_m, s.base_error_deg] for s in states]).reshape(-1, 2),
        specific_force_world=np.array([s.specific_force_world for s in states]).reshape(-1, 3),
        collapsed=collapsed,
        collapse_time_s=collapse_time,
        collapse_reason=reason,
        wall_s=wall,
        sim_s=sim,
        observations=observations,
        labels=np.array(labels) if labels else None,
    )
