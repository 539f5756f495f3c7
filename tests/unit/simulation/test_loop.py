"""The closed loop: determinism, holding and tracking with the reflex, collapse detection, settings validation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import (
    ClosedLoop,
    LoopSettings,
    Observation,
    OracleController,
    ReflexOnlyController,
    World,
)
from neckhead.simulation.scenario import Scenario, library_scenarios, load_scenario, parse_scenario, scenario_names


def _still(name: str = "still", pitch_deg: float = 0.0, roll_deg: float = 0.0, duration_s: float = 1.0) -> Scenario:
    return parse_scenario(
        {
            "name": name,
            "duration_s": duration_s,
            "target": {"keys": [[0.0, 1.0, 0.2, 0.25]]},
            "shoulders": {"keys": [[0.0, pitch_deg, roll_deg]]},
        }
    )


class _Broken:
    """A deliberately broken controller: every right-side muscle fully on, the left ones off."""

    name = "broken"

    def __init__(self, model: NeckModel) -> None:
        self.drive = np.array([1.0 if n.endswith("_r") else 0.0 for n in model.muscle_names])

    def reset(self) -> None:
        pass

    def activations(self, obs: Observation) -> np.ndarray:
        return self.drive

    def describe(self) -> dict[str, Any]:
        return {"name": self.name}


class _NaN(_Broken):
    name = "nan"

    def activations(self, obs: Observation) -> np.ndarray:
        return np.full(len(self.drive), np.nan)


def test_the_loop_is_deterministic(neck72: NeckModel) -> None:
    scenario = load_scenario("varying_shoulders")
    runs = [ClosedLoop(neck72, OracleController()).run(scenario, until_s=1.0) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].head_error_deg, runs[1].head_error_deg)
    np.testing.assert_array_equal(runs[0].face, runs[1].face)


def test_oracle_holds_a_still_target_on_tilted_shoulders(neck72: NeckModel) -> None:
    rollout = ClosedLoop(neck72, OracleController()).run(_still(pitch_deg=20.0, roll_deg=-15.0, duration_s=2.0))
    assert not rollout.collapsed
    assert rollout.head_error_deg[-50:].max() < 1.0


def test_reflex_alone_holds_without_collapse(neck72: NeckModel) -> None:
    rollout = ClosedLoop(neck72, ReflexOnlyController(neck72.n_muscles)).run(_still(duration_s=2.0))
    assert not rollout.collapsed
    assert np.all(np.isfinite(rollout.head_error_deg))


def test_collapse_detection_fires_on_a_broken_controller(neck72: NeckModel) -> None:
    scenario = _still(duration_s=6.0)
    rollout = ClosedLoop(neck72, _Broken(neck72), LoopSettings(kp=0.0, kd=0.5)).run(scenario)
    assert rollout.collapsed
    assert rollout.collapse_time_s is not None and rollout.collapse_time_s < 6.0
    assert "limit" in rollout.collapse_reason or "head error" in rollout.collapse_reason
    assert np.all(np.isfinite(rollout.head_error_deg))


def test_a_controller_returning_nan_is_reported_as_collapsed_not_propagated(neck72: NeckModel) -> None:
    rollout = ClosedLoop(neck72, _NaN(neck72)).run(_still())
    assert rollout.collapsed and "invalid activations" in rollout.collapse_reason
    assert np.all(np.isfinite(rollout.head_error_deg))


def test_labelled_run_records_one_static_optimum_per_tick(neck72: NeckModel) -> None:
    rollout = ClosedLoop(neck72, ReflexOnlyController(neck72.n_muscles)).run(_still(duration_s=0.3), label=True)
    assert rollout.labels is not None
    assert rollout.labels.shape == (len(rollout.observations), neck72.n_muscles)
    assert len(rollout.observations) == 30
    assert np.all((rollout.labels >= 0) & (rollout.labels <= 1))


def test_live_commands_override_the_scripted_world(neck72: NeckModel) -> None:
    world = World(_still())
    world.command_target(np.array([1.0, -0.5, 0.2]))
    world.command_shoulders(math.radians(10), math.radians(-5))
    assert world.target_m(0.5) == pytest.approx([1.0, -0.5, 0.2])
    assert world.shoulders_rad(0.5) == pytest.approx((math.radians(10), math.radians(-5)))
    world.command_target(None)
    world.command_shoulders(None)
    assert world.target_m(0.5) == pytest.approx([1.0, 0.2, 0.25])


def test_the_loop_does_not_change_the_shared_models_time_step(neck72: NeckModel) -> None:
    before = neck72.mj.opt.timestep
    ClosedLoop(neck72, OracleController(), LoopSettings(physics_dt_s=0.002))
    assert neck72.mj.opt.timestep == before


@pytest.mark.parametrize("name", scenario_names())
def test_every_library_scenario_runs_its_first_second_on_every_registered_model(
    registered_model: NeckModel, name: str
) -> None:
    settings = LoopSettings() if registered_model.anatomy is not None else LoopSettings(head_range_deg=20.0)
    loop = ClosedLoop(registered_model, ReflexOnlyController(registered_model.n_muscles), settings)
    rollout = loop.run(load_scenario(name), until_s=1.0)
    assert not rollout.collapsed
    assert len(rollout.t_s) == 101 and np.all(np.isfinite(rollout.head_error_deg))


def test_library_is_not_empty() -> None:
    assert len(library_scenarios()) >= 8


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("physics_dt_s", 0.01),
        ("control_hz", 0.5),
        ("kp", -1.0),
        ("kd", math.nan),
        ("look_ahead_deg", 0.0),
        ("setpoint", "tilted"),
    ],
)
def test_bad_loop_settings_are_refused_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        LoopSettings(**{field: value})  # type: ignore[arg-type]


def test_a_level_setpoint_turns_the_shoulder_tilt_into_head_error(neck72: NeckModel) -> None:
    """The 2006 assumption: the desired orientation is used as if the shoulders were level."""
    scenario = _still(pitch_deg=15.0, duration_s=3.0)
    level = ClosedLoop(neck72, OracleController(), LoopSettings(setpoint="level")).run(scenario)
    sensed = ClosedLoop(neck72, OracleController(), LoopSettings()).run(scenario)
    assert not level.collapsed
    assert level.head_error_deg[-50:].mean() == pytest.approx(15.0, abs=3.0)
    assert sensed.head_error_deg[-50:].max() < 1.0


class _CountingWorld(World):
    """A world that counts its point reads (the doll, the shoulders, the tone) by time."""

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        self.reads: dict[str, list[float]] = {"target_m": [], "shoulders_rad": [], "tone": []}

    def target_m(self, t_s: float) -> np.ndarray:
        self.reads["target_m"].append(t_s)
        return super().target_m(t_s)

    def shoulders_rad(self, t_s: float) -> tuple[float, float]:
        self.reads["shoulders_rad"].append(t_s)
        return super().shoulders_rad(t_s)

    def tone(self, t_s: float) -> float:
        self.reads["tone"].append(t_s)
        return super().tone(t_s)


def test_the_loop_reads_the_doll_shoulders_and_tone_once_per_tick(neck72: NeckModel) -> None:
    """A tick's end and the next observation are the same time: the second reuses the first's reads."""
    loop = ClosedLoop(neck72, OracleController(), LoopSettings())
    world = _CountingWorld(load_scenario("wagon_ride"))
    loop.reset(world)
    for _ in range(5):
        loop.tick()
    for name, times in world.reads.items():
        assert len(times) == 6, name  # the reset's, then one per tick
        assert len(set(times)) == 6, name


def test_a_command_between_ticks_reaches_the_next_observation(neck72: NeckModel) -> None:
    """The reuse ends when the world changes: a live target, tilt or tone set after a tick is what the next
    observation and tick see."""
    loop = ClosedLoop(neck72, OracleController(), LoopSettings())
    world = World(_still())
    loop.reset(world)
    loop.tick()
    world.command_target(np.array([1.0, -0.4, 0.3]))
    world.command_shoulders(math.radians(8.0), math.radians(-3.0))
    world.command_tone(0.7)
    obs = loop.observe()
    assert obs.tone == 0.7
    assert (obs.shoulder_pitch_rad, obs.shoulder_roll_rad) == (math.radians(8.0), math.radians(-3.0))
    state = loop.tick(obs)
    assert state.target_m.tolist() == [1.0, -0.4, 0.3] and state.tone == 0.7


@pytest.mark.parametrize("setpoint", ["sensed", "level"])
def test_the_statics_built_at_once_or_when_asked_give_the_same_rollout(neck72: NeckModel, setpoint: Any) -> None:
    """`eager_statics` only moves work: the desired lengths, the static optimum and the whole run are the same
    floats whether the balance is built in `observe` or when the optimum is asked."""
    runs = []
    for eager in (True, False):
        loop = ClosedLoop(neck72, OracleController(), LoopSettings(setpoint=setpoint))
        loop.eager_statics = eager
        loop.reset(World(load_scenario("wagon_bumps")))
        lengths, optima = [], []
        for _ in range(30):
            obs = loop.observe()
            lengths.append(obs.desired_lengths.tobytes())
            optima.append(obs.static_optimum().tobytes())
            loop.tick(obs)
        runs.append((lengths, optima, loop.data.qpos.tobytes(), loop.data.act.tobytes()))
    assert runs[0] == runs[1]


def test_a_controller_that_never_asks_for_the_optimum_never_builds_the_balance(neck72: NeckModel) -> None:
    loop = ClosedLoop(neck72, ReflexOnlyController(neck72.n_muscles), LoopSettings())
    loop.reset(World(load_scenario("tilt_left_25")))
    built: list[int] = []
    problem = loop.optimizer.problem

    def counted(*args: Any, **kwargs: Any) -> Any:
        built.append(1)
        return problem(*args, **kwargs)

    loop.optimizer.problem = counted  # type: ignore[method-assign]
    for _ in range(10):
        loop.tick()
    assert built == []
    assert loop.observe().static_optimum().shape == (neck72.n_muscles,)  # asked: built then
    assert built == [1]
