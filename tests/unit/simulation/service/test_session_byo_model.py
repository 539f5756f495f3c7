"""A third-party model in the live service: its scene carries its meshes, and it plays the library inside its range."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import model_range
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, load_scenario
from neckhead.simulation.service.session import Session, SessionConfig
from neckhead.simulation.wire import sim_pb2 as pb


def make(model: NeckModel, **kw: str) -> Session:
    return Session(SessionConfig(session_id="t", **kw), model=model)  # type: ignore[arg-type]


def cmd(seq: int, **kw: object) -> pb.ClientMessage:
    return pb.ClientMessage(seq=seq, **kw)  # type: ignore[arg-type]


def _scene(model: NeckModel) -> pb.Scene:
    return pb.ServerMessage.FromString(make(model, controller="oracle").scene_bytes).scene


def test_a_neck6d_scene_carries_every_mesh_its_geoms_index(neck6d: NeckModel) -> None:
    scene, m = _scene(neck6d), neck6d.mj
    assert len(scene.meshes) == m.nmesh > 0
    for i, mesh in enumerate(scene.meshes):
        assert mesh.name == m.mesh(i).name
        verts = np.frombuffer(mesh.vertices_f32, dtype="<f4").reshape(-1, 3)
        faces = np.frombuffer(mesh.faces_u32, dtype="<u4").reshape(-1, 3)
        assert len(verts) == m.mesh_vertnum[i] and len(faces) == m.mesh_facenum[i]
        assert faces.max() < len(verts)
    mesh_geoms = [g for b in scene.bodies for g in b.geoms if g.type == pb.GEOM_TYPE_MESH]
    assert len(mesh_geoms) == m.nmesh
    assert sorted(g.mesh for g in mesh_geoms) == list(range(m.nmesh))


def test_the_built_in_scene_stays_free_of_meshes(neck72: NeckModel) -> None:
    scene = _scene(neck72)
    assert len(scene.meshes) == 0


def test_a_neck6d_scene_names_a_layer_for_every_muscle(neck6d: NeckModel) -> None:
    """From its registry entry (the viewer's layer toggles read them); neck72's come from its anatomy table."""
    layers = [m.layer for m in _scene(neck6d).muscles]
    assert len(layers) == 72 and all(layers)
    assert {layer: layers.count(layer) for layer in set(layers)} == {"superficial": 28, "intermediate": 30, "deep": 14}


def test_a_neck6d_session_plays_library_scenarios_scaled_about_its_own_eyes(neck6d: NeckModel) -> None:
    s = make(neck6d, controller="oracle", scenario="tilt_forward_25")
    fit = model_range(neck6d)
    library = load_scenario("tilt_forward_25")
    assert s.loop.settings.head_range_deg == fit.head_deg
    assert np.array_equal(s.scenario.shoulder_keys[:, 1:], fit.scenario_factor * library.shoulder_keys[:, 1:])
    far = np.linalg.norm(library.target_keys[:, 1:] - EYE_MIDPOINT_NEUTRAL_M, axis=1)
    near = np.linalg.norm(s.scenario.target_keys[:, 1:] - neck6d.eye_midpoint_neutral_m, axis=1)
    assert np.allclose(near, far)
    assert s.apply(cmd(1, play_scenario=pb.PlayScenario(name="tilt_left_25"))) is None
    assert s.scenario.shoulder_keys[0, 2] == pytest.approx(25.0 * fit.scenario_factor)
    for _ in range(20):
        s.tick()
    assert not s.collapsed and s.state.head_error_deg < 10.0


def test_a_looping_world_holds_times_before_the_start_and_wraps_those_past_the_end() -> None:
    from neckhead.simulation.service.session import LoopingWorld

    w = LoopingWorld(load_scenario("varying_shoulders"))
    d = w.scenario.duration_s
    assert w.shoulders_rad(-0.001) == w.scenario.shoulders_rad(0.0)
    assert w.shoulders_rad(d + 1.5) == pytest.approx(w.scenario.shoulders_rad(1.5))
    np.testing.assert_allclose(
        w.shoulders_path_rad(np.array([-0.001, d + 1.5])), w.scenario.shoulders_path_rad(np.array([0.0, 1.5]))
    )


@pytest.mark.parametrize("name", ["neck72", "neck6d"])
def test_a_moving_shoulder_session_starts_without_a_jolt(name: str, request: pytest.FixtureRequest) -> None:
    model: NeckModel = request.getfixturevalue(name)
    s = make(model, controller="oracle", scenario="varying_shoulders")
    worst = 0.0
    for _ in range(30):
        s.tick()
        worst = max(worst, s.state.head_error_deg)
    assert worst < 5.0
