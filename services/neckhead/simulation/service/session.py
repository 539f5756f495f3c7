"""A simulation session, framework-free: one character in the closed loop, its live commands, controller fallback,
frames and recording; and the paced driver that runs it (on a thread or in a worker process: `runner.py`).

The session is single-threaded: only its driver touches the loop. Commands arrive through the driver's inbox and
are validated here (a refused one yields an Error naming the field; the session goes on). SetBase moves the wagon
(`world.py`: along a blend, never a jump). The voluntary controller
sits in a `ControllerSlot`: when it raises (the inference API refused the connection, timed out, or went away) the
slot switches to the reflex alone (zero voluntary drive), reports fallback with the reason in every frame, sends a
Notice, and retries in a background thread every `retry_s`; the driver swaps the rebuilt controller in at the next
tick and sends a Notice again. The sim thread never waits for the retry.

Pacing: simulated time follows the wall clock × time_scale from an anchor (re-anchored on pause, resume, a new
time scale or scenario), catching up at most `MAX_CATCH_UP_S` (beyond that it drops time rather than racing);
unpaced (`paced=False`) it runs as fast as it can (the benchmark's headroom). Frames are published at the highest
stream rate any client asked for; `Mailbox` gives each client the newest frame only (latest frame wins).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import model_range
from neckhead.simulation.loop import ClosedLoop, LoopSettings, Observation, VoluntaryController, asks_static_optimum
from neckhead.simulation.recording import RecordingRing, encode_recording, tick_row
from neckhead.simulation.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    loads_scenario,
    scale_scenario,
    scenario_names,
)
from neckhead.simulation.service import stream
from neckhead.simulation.service.world import BASE_LIMIT_M, LiveWorld
from neckhead.simulation.wire import sim_pb2 as pb

T = TypeVar("T")

DEFAULT_SCENARIO = "level_doll_orbit"
"""Calm: level shoulders, the doll circling slowly in front (it loops seamlessly after its 20 s)."""
BUILTIN_CONTROLLERS = ("oracle", "reflex")
TIME_SCALE_RANGE = (0.1, 2.0)
STREAM_HZ_RANGE = (10.0, 120.0)
SHOULDER_LIMIT_DEG = 30.0
TARGET_LIMIT_M = 5.0
TARGET_MIN_DISTANCE_M = 0.25
MAX_STEP_TICKS = 1000
MAX_CATCH_UP_S = 0.25
LOOP_SETTINGS = LoopSettings()
"""bench sim's settings: 1 ms physics, 100 Hz control, kp 50, kd 2, look-ahead 10°."""


class CommandError(ValueError):
    """A refused command: the field at fault (e.g. "set_shoulders.pitch_deg") and why."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


def check_stream_hz(hz: float) -> float:
    lo, hi = STREAM_HZ_RANGE
    if not math.isfinite(hz) or not lo <= hz <= hi:
        raise CommandError("set_stream_rate.hz", f"must be a number from {lo:g} to {hi:g} frames per second, got {hz}")
    return float(hz)


class Mailbox(Generic[T]):
    """A single slot: `put` replaces what is there (latest wins), `take` empties it. Thread-safe; `notify` (if
    given) is called after each put, e.g. to wake an asyncio sender."""

    def __init__(self, notify: Callable[[], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._item: T | None = None
        self._notify = notify
        self.puts = 0
        self.replaced = 0

    def put(self, item: T) -> None:
        with self._lock:
            if self._item is not None:
                self.replaced += 1
            self._item = item
            self.puts += 1
        if self._notify is not None:
            self._notify()

    def take(self) -> T | None:
        with self._lock:
            item, self._item = self._item, None
            return item


# --- controllers ---------------------------------------------------------------------------------------------

ControllerFactory = Callable[[str, NeckModel], VoluntaryController]


def default_factory(api_timeout_s: float) -> ControllerFactory:
    def build(spec: str, model: NeckModel) -> VoluntaryController:
        from neckhead.control.controllers import build_controller

        return build_controller(spec, model, api_timeout_s=api_timeout_s)

    return build


def _kind(controller: VoluntaryController) -> str:
    return str(controller.describe().get("kind", controller.name))


class ControllerSlot:
    """The requested voluntary controller, or the reflex alone while it is unavailable (never silently)."""

    def __init__(
        self,
        name: str,
        spec: str,
        model: NeckModel,
        factory: ControllerFactory,
        *,
        retry_s: float,
        notice: Callable[[str, str], None],
    ) -> None:
        self.name, self.spec, self.model = name, spec, model
        self._factory, self._retry_s, self._notice = factory, retry_s, notice
        self._zeros = np.zeros(model.n_muscles)
        self.controller: VoluntaryController | None = None
        self.fallback, self.reason = False, ""
        self.latency_ms = 0.0
        self.failures = 0
        self._recovered: VoluntaryController | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._retrying: threading.Thread | None = None
        try:
            self.controller = factory(spec, model)
        except Exception as exc:  # unreachable at start: run on the reflex and keep trying
            self._enter_fallback(f"cannot build controller {name!r}: {exc}")

    @property
    def asks_optimum(self) -> bool:
        """Whether the active controller reads the static optimum every tick (the oracle): the loop then builds
        the whole statics problem at once (`ClosedLoop.eager_statics`)."""
        return not self.fallback and asks_static_optimum(self.controller)

    @property
    def preferred_setpoint(self) -> str | None:
        return getattr(self.controller, "preferred_setpoint", None) if self.controller is not None else None

    def state(self) -> dict[str, Any]:
        active = "reflex" if self.fallback or self.controller is None else self.name
        kind = "reflex_only" if self.fallback or self.controller is None else _kind(self.controller)
        return {
            "requested": self.name,
            "active": active,
            "fallback": self.fallback,
            "reason": self.reason,
            "kind": kind,
        }

    def poll_recovery(self) -> bool:
        """Swap in a controller the retry thread rebuilt (sim thread only); True when it did."""
        with self._lock:
            ctrl, self._recovered = self._recovered, None
        if ctrl is None:
            return False
        self.controller, self.fallback, self.reason = ctrl, False, ""
        self._notice("info", f"controller {self.name!r} is back: voluntary control resumed")
        return True

    def activations(self, obs: Observation) -> np.ndarray:
        if self.fallback or self.controller is None:
            self.latency_ms = 0.0
            return self._zeros
        t0 = time.perf_counter()
        try:
            out = np.asarray(self.controller.activations(obs), dtype=np.float64)
        except Exception as exc:
            self.latency_ms = (time.perf_counter() - t0) * 1e3
            self._enter_fallback(f"controller {self.name!r} failed: {exc}")
            return self._zeros
        self.latency_ms = (time.perf_counter() - t0) * 1e3
        return out

    def _enter_fallback(self, reason: str) -> None:
        self.fallback, self.reason = True, reason
        self.failures += 1
        self._notice("warning", f"{reason}; the reflex alone holds the head (retrying every {self._retry_s:g} s)")
        if self._retrying is None or not self._retrying.is_alive():
            self._retrying = threading.Thread(target=self._retry, name=f"retry-{self.name}", daemon=True)
            self._retrying.start()

    def _retry(self) -> None:
        while not self._stop.wait(self._retry_s):
            try:
                ctrl = self._factory(self.spec, self.model)
            except Exception:
                continue
            with self._lock:
                self._recovered = ctrl
            return

    def close(self) -> None:
        self._stop.set()


# --- the session ---------------------------------------------------------------------------------------------


LoopingWorld = LiveWorld
"""A scenario's paths repeated after its duration (level_doll_orbit closes on itself after 20 s): `world.py`."""


@dataclass(frozen=True)
class SessionConfig:
    session_id: str
    model: str = "neck72"
    controller: str = "reflex"
    """A name: "oracle", "reflex" or a key of `controllers`."""
    controllers: dict[str, str] = field(default_factory=dict)
    """Named controller specs (URL of the inference API, model directory) the session may switch to."""
    scenario: str = DEFAULT_SCENARIO
    scenario_json: str | None = None
    stream_hz: float = 60.0
    time_scale: float = 1.0
    paced: bool = True
    loop_scenario: bool = True
    api_timeout_s: float = 0.2
    retry_s: float = 0.5
    recording_s: float = 600.0
    activation_encoding: stream.Encoding = "uint8"
    meshes_url: str = ""

    def spec_of(self, name: str) -> str:
        if name in BUILTIN_CONTROLLERS:
            return name
        return self.controllers[name]

    def controller_names(self) -> list[str]:
        return [*BUILTIN_CONTROLLERS, *(n for n in self.controllers if n not in BUILTIN_CONTROLLERS)]


def load_session_model(name: str) -> NeckModel:
    from neckhead.biomech.registry import load_registered

    return load_registered(name)


class Session:
    """One character: the loop, its world and controller, the live state the frames report, the recording."""

    def __init__(
        self,
        config: SessionConfig,
        *,
        model: NeckModel | None = None,
        factory: ControllerFactory | None = None,
        settings: LoopSettings = LOOP_SETTINGS,
    ) -> None:
        self.config = config
        self.model = model if model is not None else load_session_model(config.model)
        # a registered third-party model plays the library scaled into its range, its desired head clamped to it
        self.fit = model_range(self.model)
        self.base_settings = replace(settings, head_range_deg=min(settings.head_range_deg, self.fit.head_deg))
        self.notices: deque[bytes] = deque(maxlen=64)
        self._factory = factory or default_factory(config.api_timeout_s)
        self.layout = stream.ModelLayout.of(self.model)
        scenario = (
            loads_scenario(config.scenario_json, "scenario")
            if config.scenario_json
            else self._fitted(load_scenario(config.scenario))
        )
        self.slot = self._make_slot(config.controller)
        self.scenario: Scenario = scenario
        self.loop = self._new_loop(scenario)
        self.world: LiveWorld = self._world(scenario)
        self.state = self.loop.reset(self.world)
        self.paused = False
        self.collapsed, self.collapse_reason = False, ""
        self.time_scale = config.time_scale
        self.last_command_seq = 0
        self.frame_seq = 0
        self.ticks = 0
        self.anchor_dirty = True
        self.realtime_factor = 0.0
        ticks = max(1, round(config.recording_s * settings.control_hz))
        self.recording = RecordingRing(self.model.muscle_names, ticks)
        self._record()
        self.scene_bytes = stream.encode_scene(
            stream.build_scene(
                self.model,
                session_id=config.session_id,
                physics_dt_s=self.loop.settings.physics_dt_s,
                control_hz=self.loop.settings.control_hz,
                stream_hz=config.stream_hz,
                scenarios=list(scenario_names()),
                controllers=config.controller_names(),
                target_m=self.state.target_m,
                meshes_url=config.meshes_url,
            )
        )

    # --- building blocks ---
    def notice(self, level: str, message: str) -> None:
        self.notices.append(stream.notice_message(level, message))

    def _make_slot(self, name: str) -> ControllerSlot:
        return ControllerSlot(
            name, self.config.spec_of(name), self.model, self._factory, retry_s=self.config.retry_s, notice=self.notice
        )

    def _fitted(self, scenario: Scenario) -> Scenario:
        """A library scenario scaled into the model's declared range (as is for neck72; uploaded JSON never)."""
        factor = self.fit.scenario_factor
        return scenario if factor == 1.0 else scale_scenario(scenario, factor, self.model.eye_midpoint_neutral_m)

    def _world(self, scenario: Scenario) -> LiveWorld:
        return LiveWorld(scenario, loop=self.config.loop_scenario)

    def _settings_for(self, scenario: Scenario) -> LoopSettings:
        changes: dict[str, Any] = {}
        if scenario.dt_s is not None:
            changes["physics_dt_s"] = scenario.dt_s
        if self.slot.preferred_setpoint is not None:
            changes["setpoint"] = self.slot.preferred_setpoint
        return replace(self.base_settings, **changes) if changes else self.base_settings

    def _new_loop(self, scenario: Scenario) -> ClosedLoop:
        from neckhead.simulation.loop import ReflexOnlyController

        # the slot supplies the voluntary activations (tick(voluntary=...)); the loop's own controller is unused
        return ClosedLoop(self.model, ReflexOnlyController(self.model.n_muscles), self._settings_for(scenario))

    @property
    def t_s(self) -> float:
        return self.loop.t_s

    @property
    def tick_s(self) -> float:
        s = self.loop.settings
        return s.steps_per_tick * s.physics_dt_s

    @property
    def running(self) -> bool:
        return not self.paused and not self.collapsed

    def _start(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.loop = self._new_loop(scenario)
        self.world = self._world(scenario)
        self.state = self.loop.reset(self.world)
        self.collapsed, self.collapse_reason = False, ""
        self.recording.clear()
        self._record()
        self.anchor_dirty = True

    def _keep_setpoint(self) -> None:
        """After a controller change: a loop with the new controller's setpoint, carrying the physical state."""
        want = self._settings_for(self.scenario)
        if want == self.loop.settings:
            return
        old = self.loop
        new = ClosedLoop(self.model, old.controller, want)
        new.reset(self.world)
        for name in ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat"):
            getattr(new.data, name)[:] = getattr(old.data, name)
        new.data.time = old.data.time
        new.t_s = old.t_s
        import mujoco

        mujoco.mj_forward(new.mj, new.data)
        self.loop = new

    # --- the loop ---
    def tick(self) -> None:
        if self.slot.poll_recovery():
            self._keep_setpoint()
        self.loop.eager_statics = self.slot.asks_optimum
        obs = self.loop.observe()
        voluntary = self.slot.activations(obs)
        state = self.loop.tick(obs, voluntary=voluntary)
        self.ticks += 1
        if state.collapsed:
            self.collapsed, self.collapse_reason = True, state.collapse_reason
            self.notice(
                "error",
                f"the character collapsed at t = {state.t_s:.2f} s ({state.collapse_reason}); "
                "send Reset or PlayScenario to start again",
            )
            if math.isfinite(state.head_error_deg):
                self.state = state
            return
        self.state = state
        self.world.settle(state.t_s)
        self._record()

    def _record(self) -> None:
        s = self.state
        ty, tp = s.target_base_deg
        self.recording.append(
            tick_row(
                t_s=s.t_s,
                head_yaw_deg=s.head_yaw_world_deg,
                head_pitch_deg=s.head_pitch_world_deg,
                target_yaw_deg=ty,
                target_pitch_deg=tp,
                shoulder_pitch_deg=s.shoulder_pitch_deg,
                shoulder_roll_deg=s.shoulder_roll_deg,
                head_error_deg=s.head_error_deg,
                gaze_error_deg=s.gaze_error_deg,
                activations=s.activations,
                face=s.face,
                base_m=s.base_m,
                base_error_m=s.base_error_m,
                base_error_deg=s.base_error_deg,
                specific_force_m_s2=s.specific_force_world,
            )
        )

    # --- frames ---
    def frame_state(self) -> dict[str, Any]:
        s = self.state
        return {
            "face": s.face,
            "target_m": s.target_m,
            "shoulder_pitch_deg": s.shoulder_pitch_deg,
            "shoulder_roll_deg": s.shoulder_roll_deg,
            "head_error_deg": s.head_error_deg,
            "gaze_error_deg": s.gaze_error_deg,
            "head_yaw_deg": s.head_yaw_world_deg,
            "head_pitch_deg": s.head_pitch_world_deg,
            "realtime_factor": self.realtime_factor,
            "controller_latency_ms": self.slot.latency_ms,
            "time_scale": self.time_scale,
            "controller": self.slot.state(),
            "paused": self.paused,
            "scenario": self.scenario.name,
            "collapsed": self.collapsed,
            "collapse_reason": self.collapse_reason,
            "last_command_seq": self.last_command_seq,
            "tone": s.tone,
            "base_m": s.base_m,
            "base_live": self.world.base_live,
            "specific_force_m_s2": s.specific_force_world,
        }

    def frame_bytes(self) -> bytes:
        self.frame_seq += 1
        return stream.build_frame(
            self.loop.mj,
            self.loop.data,
            self.layout,
            seq=self.frame_seq,
            sim_time_s=self.t_s,
            state=self.frame_state(),
            encoding=self.config.activation_encoding,
        )

    def status(self) -> dict[str, Any]:
        return {
            "id": self.config.session_id,
            "model": self.model.name,
            "scenario": self.scenario.name,
            "controller": self.slot.state(),
            "sim_time_s": self.t_s,
            "paused": self.paused,
            "time_scale": self.time_scale,
            "collapsed": self.collapsed,
            "realtime_factor": self.realtime_factor,
            "ticks": self.ticks,
            "recording_rows": len(self.recording),
        }

    def recording_bytes(self, fmt: str) -> bytes:
        return encode_recording(self.recording.table(), fmt)  # type: ignore[arg-type]

    # --- commands ---
    def apply(self, msg: pb.ClientMessage) -> bytes | None:
        """Apply one command; an Error message (ServerMessage bytes) when it is refused, else None."""
        try:
            self._apply(msg)
        except CommandError as exc:
            return stream.error_message(msg.seq, exc.field, exc.message)
        if msg.seq:
            self.last_command_seq = max(self.last_command_seq, int(msg.seq))
        return None

    def _apply(self, msg: pb.ClientMessage) -> None:
        kind = msg.WhichOneof("command")
        if kind is None:
            raise CommandError("command", "the message carries no command")
        handler = self._COMMANDS.get(kind)
        if handler is None:  # pragma: no cover - every oneof member has a handler
            raise CommandError(kind, "unsupported command")
        handler(self, msg)

    def _move_target(self, msg: pb.ClientMessage) -> None:
        self.world.command_target(self._check_target(list(msg.move_target.position_m)))

    def _release_target(self, msg: pb.ClientMessage) -> None:
        self.world.command_target(None)

    def _set_shoulders(self, msg: pb.ClientMessage) -> None:
        pitch, roll = (
            self._check_angle(f"set_shoulders.{f}", getattr(msg.set_shoulders, f)) for f in ("pitch_deg", "roll_deg")
        )
        self.world.move_shoulders(math.radians(pitch), math.radians(roll), self.t_s)  # smoothly, never a jump

    def _set_base(self, msg: pb.ClientMessage) -> None:
        self.world.move_base(self._check_base(list(msg.set_base.position_m)), self.t_s)

    def _release_base(self, msg: pb.ClientMessage) -> None:
        self.world.move_base(None, self.t_s)

    def _set_tone(self, msg: pb.ClientMessage) -> None:
        tone = float(msg.set_tone.tone)
        if not (math.isfinite(tone) and 0.0 <= tone <= 1.0):
            raise CommandError("set_tone.tone", f"must be from 0 (relaxed) to 1 (tense), got {tone}")
        self.world.command_tone(tone)

    def _play_scenario(self, msg: pb.ClientMessage) -> None:
        scenario = self._check_scenario(msg.play_scenario)
        self._start(self._fitted(scenario) if msg.play_scenario.WhichOneof("source") == "name" else scenario)

    def _pause(self, msg: pb.ClientMessage) -> None:
        self.paused, self.anchor_dirty = True, True

    def _resume(self, msg: pb.ClientMessage) -> None:
        self.paused, self.anchor_dirty = False, True

    def _reset(self, msg: pb.ClientMessage) -> None:
        self._start(self.scenario)

    def _step(self, msg: pb.ClientMessage) -> None:
        if not self.paused:
            raise CommandError("step", "step only while paused (send Pause first)")
        n = int(msg.step.ticks) or 1
        if n > MAX_STEP_TICKS:
            raise CommandError("step.ticks", f"at most {MAX_STEP_TICKS} ticks per step, got {n}")
        for _ in range(n):
            if self.collapsed:
                break
            self.tick()

    def _set_time_scale(self, msg: pb.ClientMessage) -> None:
        scale = float(msg.set_time_scale.scale)
        lo, hi = TIME_SCALE_RANGE
        if not math.isfinite(scale) or not lo <= scale <= hi:
            raise CommandError("set_time_scale.scale", f"must be from {lo:g} to {hi:g}, got {scale}")
        self.time_scale, self.anchor_dirty = scale, True

    def _switch_controller(self, msg: pb.ClientMessage) -> None:
        name = msg.switch_controller.controller
        if name not in self.config.controller_names():
            raise CommandError(
                "switch_controller.controller",
                f"unknown controller {name!r}; one of {', '.join(self.config.controller_names())}",
            )
        self.slot.close()
        self.slot = self._make_slot(name)
        self._keep_setpoint()

    def _set_stream_rate(self, msg: pb.ClientMessage) -> None:
        check_stream_hz(float(msg.set_stream_rate.hz))  # the rate itself is the connection's (runner)

    _COMMANDS: ClassVar[dict[str, Callable[[Session, pb.ClientMessage], None]]] = {
        "move_target": _move_target,
        "release_target": _release_target,
        "set_shoulders": _set_shoulders,
        "set_tone": _set_tone,
        "set_base": _set_base,
        "release_base": _release_base,
        "play_scenario": _play_scenario,
        "pause": _pause,
        "resume": _resume,
        "reset": _reset,
        "step": _step,
        "set_time_scale": _set_time_scale,
        "switch_controller": _switch_controller,
        "set_stream_rate": _set_stream_rate,
    }
    """The ClientMessage `command` oneof member -> its handler."""

    def _check_target(self, pos: list[float]) -> np.ndarray:
        f = "move_target.position_m"
        if len(pos) != 3:
            raise CommandError(f, f"needs 3 numbers (x, y, z in metres), got {len(pos)}")
        if not all(math.isfinite(v) for v in pos):
            raise CommandError(f, f"must be finite, got {pos}")
        p = np.asarray(pos, dtype=np.float64)
        if np.max(np.abs(p)) > TARGET_LIMIT_M:
            raise CommandError(f, f"each coordinate must be within ±{TARGET_LIMIT_M:g} m, got {pos}")
        eye = self.loop.eyes.eye_point(self.loop.data)
        if float(np.linalg.norm(p - eye)) < TARGET_MIN_DISTANCE_M:
            raise CommandError(f, f"the doll must stay at least {TARGET_MIN_DISTANCE_M:g} m from the eyes")
        return p

    def _check_base(self, pos: list[float]) -> np.ndarray:
        f = "set_base.position_m"
        if len(pos) != 3:
            raise CommandError(f, f"needs 3 numbers (x, y, z in metres), got {len(pos)}")
        if not all(math.isfinite(v) for v in pos):
            raise CommandError(f, f"must be finite, got {pos}")
        p = np.asarray(pos, dtype=np.float64)
        if np.max(np.abs(p)) > BASE_LIMIT_M:
            raise CommandError(f, f"each coordinate must be within ±{BASE_LIMIT_M:g} m of the origin, got {pos}")
        # the eyes ride on the base: the doll (where it is now) must stay clear of where they will be
        eye = self.loop.eyes.eye_point(self.loop.data) + (p - np.asarray(self.state.base_m, dtype=np.float64))
        if float(np.linalg.norm(np.asarray(self.state.target_m) - eye)) < TARGET_MIN_DISTANCE_M:
            raise CommandError(f, f"the eyes would come within {TARGET_MIN_DISTANCE_M:g} m of the doll")
        return p

    @staticmethod
    def _check_angle(f: str, value: float) -> float:
        v = float(value)
        if not math.isfinite(v) or abs(v) > SHOULDER_LIMIT_DEG:
            raise CommandError(f, f"must be a finite angle within ±{SHOULDER_LIMIT_DEG:g} degrees, got {v}")
        return v

    @staticmethod
    def _check_scenario(play: pb.PlayScenario) -> Scenario:
        source = play.WhichOneof("source")
        if source == "name":
            if play.name not in scenario_names():
                raise CommandError(
                    "play_scenario.name", f"unknown scenario {play.name!r}; one of {', '.join(scenario_names())}"
                )
            return load_scenario(play.name)
        if source == "json":
            try:
                return loads_scenario(play.json, "play_scenario.json")
            except ScenarioError as exc:
                where = f"play_scenario.json.{exc.path}" if getattr(exc, "path", "") else "play_scenario.json"
                raise CommandError(where, str(exc)) from None
        raise CommandError("play_scenario", "give a scenario name or its JSON text")

    def close(self) -> None:
        self.slot.close()


# --- the driver ----------------------------------------------------------------------------------------------

Emit = Callable[[tuple[Any, ...]], None]
InboxGet = Callable[[float], "tuple[Any, ...] | None"]


class Driver:
    """Runs a session in real time × time_scale (or unpaced), applies the inbox, publishes frames.

    Inbox items: ("cmd", client_id, ClientMessage bytes), ("rate", hz), ("call", req_id, "status"|"recording",
    arg), ("stop",). Emitted: ("frame", bytes), ("msg", client_id or None for all, bytes), ("reply", req_id, value).
    """

    def __init__(self, session: Session, emit: Emit, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.session, self.emit, self.clock = session, emit, clock
        self.publish_hz = session.config.stream_hz
        self._anchor = (0.0, 0.0)
        self._samples: deque[tuple[float, float]] = deque()
        self.dropped_s = 0.0
        self.stopped = False

    def handle(self, item: tuple[Any, ...]) -> None:
        s = self.session
        kind = item[0]
        if kind == "cmd":
            _, client, data = item
            try:
                msg = pb.ClientMessage.FromString(data)
            except Exception:
                self.emit(("msg", client, stream.error_message(0, "", "not a ClientMessage")))
                return
            error = s.apply(msg)
            if error is not None:
                self.emit(("msg", client, error))
        elif kind == "rate":
            self.publish_hz = min(max(float(item[1]), STREAM_HZ_RANGE[0]), STREAM_HZ_RANGE[1])
        elif kind == "call":
            _, req, name, arg = item
            try:
                value: Any = s.status() if name == "status" else s.recording_bytes(arg)
            except Exception as exc:
                value = exc
            self.emit(("reply", req, value))
        elif kind == "stop":
            self.stopped = True

    def _flush_notices(self) -> None:
        while self.session.notices:
            self.emit(("msg", None, self.session.notices.popleft()))

    def _rtf(self, now: float) -> None:
        self._samples.append((now, self.session.t_s))
        while len(self._samples) > 2 and now - self._samples[0][0] > 1.0:
            self._samples.popleft()
        w0, s0 = self._samples[0]
        if now - w0 > 0.05:
            self.session.realtime_factor = (self.session.t_s - s0) / (now - w0)

    def run(self, inbox_get: InboxGet) -> None:
        s = self.session
        next_frame = self.clock()
        while not self.stopped:
            self._drain(inbox_get)
            if self.stopped:
                break
            self._advance(self.clock(), next_frame)
            self._flush_notices()
            next_frame = self._publish(self.clock(), next_frame)
            if s.running and not s.config.paced:
                continue
            self._wait(inbox_get, next_frame)
        s.close()

    def _drain(self, inbox_get: InboxGet) -> None:
        """Handle every item waiting in the inbox (none after a stop)."""
        item = inbox_get(0.0)
        while item is not None and not self.stopped:
            self.handle(item)
            item = inbox_get(0.0) if not self.stopped else None

    def _advance(self, now: float, frame_due: float) -> None:
        """Re-anchor when due; tick up to the wall clock × time_scale (paced) or once (unpaced). Catching up stops
        when the next frame is due, so that a short CPU costs the stream no frames: the next pass goes on."""
        s = self.session
        if s.anchor_dirty or not s.running:
            self._anchor, s.anchor_dirty = (now, s.t_s), False
        if not s.running:
            return
        if not s.config.paced:
            s.tick()
            return
        due = self._anchor[1] + s.time_scale * (now - self._anchor[0])
        if due - s.t_s > MAX_CATCH_UP_S:  # too far behind: drop time rather than race
            self.dropped_s += due - s.t_s - MAX_CATCH_UP_S
            self._anchor = (now, s.t_s + MAX_CATCH_UP_S)
            due = s.t_s + MAX_CATCH_UP_S
        deadline = min(now + 0.05, frame_due)
        ticked = False
        while s.running and s.t_s + 0.5 * s.tick_s <= due and (not ticked or self.clock() < deadline):
            s.tick()
            ticked = True

    def _publish(self, now: float, next_frame: float) -> float:
        """Emit a frame when one is due; the next frame's due time."""
        if now < next_frame:
            return next_frame
        self._rtf(now)
        self.emit(("frame", self.session.frame_bytes()))
        period = 1.0 / self.publish_hz
        return next_frame + period if now - next_frame < period else now + period

    def _wait(self, inbox_get: InboxGet, next_frame: float) -> None:
        """Sleep on the inbox until the next frame or tick is due, handling an item that arrives."""
        s = self.session
        wake = next_frame
        if s.running:
            wake = min(wake, self._anchor[0] + (s.t_s + s.tick_s - self._anchor[1]) / max(s.time_scale, 1e-6))
        timeout = max(0.0, wake - self.clock())
        item = inbox_get(timeout)
        if item is not None:
            self.handle(item)
