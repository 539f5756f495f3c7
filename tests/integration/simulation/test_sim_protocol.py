"""The simulation service over the wire: a real server (uvicorn subprocess, sessions in worker processes), a real
inference API for the network controller, the generated protobuf code and a WebSocket client."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from helpers import Proc, create, next_of, open_stream, recv, send, start_inference, start_sim
from inference_fixtures import ModelSet
from websockets.exceptions import ConnectionClosed

from neckhead.biomech.names import MUSCLES
from neckhead.simulation.recording import read_recording, recording_columns
from neckhead.simulation.wire import sim_pb2 as pb

ROOT = Path(__file__).resolve().parents[3]


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_scene_first_then_frames(sim: Proc) -> None:
    s = create(sim.url, controller="oracle")
    assert set(s) == {"id", "model", "controller", "scenario", "stream"} and s["scenario"] == "level_doll_orbit"
    with open_stream(sim.ws, s) as ws:
        first = recv(ws)
        assert first.WhichOneof("kind") == "scene"
        scene = first.scene
        assert scene.session_id == s["id"] and scene.model_name == "neck72" and len(scene.muscles) == 72
        assert [m.name for m in scene.muscles] == list(MUSCLES)
        assert scene.bodies[scene.head_body].name == "skull" and scene.bodies[scene.base_body].name == "thorax"
        assert "sda" in scene.controllers and "level_doll_orbit" in scene.scenarios and scene.stream_hz == 60
        frames = [next_of(ws, "frame") for _ in range(10)]
    seqs = [f.seq for f in frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == 10
    for f in frames:
        assert len(f.body_pos) == 3 * len(scene.bodies) and len(f.body_quat) == 4 * len(scene.bodies)
        assert len(f.activations) == 72 and f.activation_encoding == pb.ACTIVATION_ENCODING_UINT8
        assert sum(f.tendon_point_counts) * 3 == len(f.tendon_points) and len(f.eye_angles_deg) == 4
        assert f.controller.active == "oracle" and not f.controller.fallback
        assert len(pb.ServerMessage(frame=f).SerializeToString()) <= 4096
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


BAD: list[tuple[dict[str, Any], str]] = [
    ({"move_target": pb.MoveTarget(position_m=[1.0, math.nan, 0.3])}, "move_target.position_m"),
    ({"move_target": pb.MoveTarget(position_m=[1.0])}, "move_target.position_m"),
    ({"set_shoulders": pb.SetShoulders(pitch_deg=75.0)}, "set_shoulders.pitch_deg"),
    ({"set_shoulders": pb.SetShoulders(roll_deg=math.nan)}, "set_shoulders.roll_deg"),
    ({"play_scenario": pb.PlayScenario(name="nope")}, "play_scenario.name"),
    ({"play_scenario": pb.PlayScenario(json="{bad json")}, "play_scenario.json"),
    ({"set_time_scale": pb.SetTimeScale(scale=5.0)}, "set_time_scale.scale"),
    ({"switch_controller": pb.SwitchController(controller="nope")}, "switch_controller.controller"),
    ({"set_stream_rate": pb.SetStreamRate(hz=1.0)}, "set_stream_rate.hz"),
    ({"step": pb.Step(ticks=1)}, "step"),
]


def test_every_bad_command_gets_an_error_and_the_session_goes_on(sim: Proc) -> None:
    s = create(sim.url, controller="reflex")
    with open_stream(sim.ws, s) as ws:
        next_of(ws, "scene")
        for seq, (command, _) in enumerate(BAD, start=1):
            send(ws, seq, **command)
        errors: dict[int, pb.Error] = {}
        deadline = time.monotonic() + 5
        while len(errors) < len(BAD) and time.monotonic() < deadline:
            msg = recv(ws)
            if msg.WhichOneof("kind") == "error":
                errors[msg.error.command_seq] = msg.error
        assert sorted(errors) == list(range(1, len(BAD) + 1))
        for seq, (_, field) in enumerate(BAD, start=1):
            assert errors[seq].field.startswith(field) and errors[seq].message
        t0 = next_of(ws, "frame").sim_time_s
        send(ws, 50, move_target=pb.MoveTarget(position_m=[1.0, 0.4, 0.4]))
        deadline = time.monotonic() + 3
        while True:
            f = next_of(ws, "frame")
            if f.last_command_seq >= 50:
                break
            assert time.monotonic() < deadline
        np.testing.assert_allclose(list(f.target_m), [1.0, 0.4, 0.4], atol=1e-6)
        assert f.sim_time_s > t0
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


@pytest.mark.parametrize(("payload", "code"), [("text", 1003), (b"\xff\xff\xff\xff", 1007), (b"x" * 300_000, 1009)])
def test_bad_messages_close_the_socket_and_the_session_survives(sim: Proc, payload: str | bytes, code: int) -> None:
    s = create(sim.url, controller="reflex")
    with open_stream(sim.ws, s) as ws:
        next_of(ws, "scene")
        ws.send(payload)
        with pytest.raises(ConnectionClosed) as info:
            for _ in range(1000):
                ws.recv(timeout=5)
        assert info.value.rcvd is not None and info.value.rcvd.code == code
    with open_stream(sim.ws, s) as ws:  # reconnect: the same session, still running
        assert next_of(ws, "scene").session_id == s["id"]
        t0 = next_of(ws, "frame").sim_time_s
        time.sleep(0.3)
        assert next_of(ws, "frame").sim_time_s > t0
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


def test_rest_validates_before_starting(sim: Proc) -> None:
    r = httpx.post(f"{sim.url}/v1/sessions", json={"controller": "nope"})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "controller"
    assert httpx.post(f"{sim.url}/v1/sessions", json={"scenario": "nope"}).json()["field"] == "scenario"
    assert httpx.post(f"{sim.url}/v1/sessions", json={"model": "nope"}).status_code == 404
    r = httpx.post(f"{sim.url}/v1/sessions", json={"bogus": 1})
    assert r.status_code == 422 and r.json()["field"] == "bogus"
    assert httpx.get(f"{sim.url}/v1/sessions/nope").status_code == 404
    assert httpx.get(f"{sim.url}/v1/models/neck72/meshes").json()["meshes"] == []
    assert {c["name"] for c in httpx.get(f"{sim.url}/v1/controllers").json()} >= {"oracle", "reflex", "sda"}
    assert any(sc["default"] for sc in httpx.get(f"{sim.url}/v1/scenarios").json())
    foreign = httpx.post(f"{sim.url}/v1/sessions", json={"controller": "http://127.0.0.2:1/other"})
    assert foreign.status_code == 422 and foreign.json()["field"] == "controller"


def test_beyond_max_sessions_is_429(sim: Proc) -> None:
    made = [create(sim.url, controller="reflex") for _ in range(3)]
    r = httpx.post(f"{sim.url}/v1/sessions", json={"controller": "reflex"}, timeout=30)
    assert r.status_code == 429, r.text
    listed = httpx.get(f"{sim.url}/v1/sessions").json()
    assert {x["id"] for x in listed} == {m["id"] for m in made}
    assert all("sim_time_s" in x and "clients" in x and x["controller"]["active"] == "reflex" for x in listed)
    for m in made:
        assert httpx.delete(f"{sim.url}/v1/sessions/{m['id']}").status_code == 204


def test_a_slow_client_gets_fewer_frames_while_memory_stays_flat_and_time_runs(sim: Proc) -> None:
    s = create(sim.url, controller="oracle")
    url = f"{sim.url}/v1/sessions/{s['id']}"
    with open_stream(sim.ws, s, max_queue=1) as ws:
        next_of(ws, "scene")
        first = next_of(ws, "frame")
        wall0, rss0, st0 = time.monotonic(), _rss_kb(sim.proc.pid), httpx.get(url).json()
        seen = [first]
        for _ in range(5):
            time.sleep(1.0)
            seen.append(next_of(ws, "frame"))
        wall, rss1, st1 = time.monotonic() - wall0, _rss_kb(sim.proc.pid), httpx.get(url).json()
    # the session never waited for this client: simulated time ran on with the wall clock (a session that waited
    # would have simulated about the 6 frames taken, 0.1 s; a loaded 2-core machine may run it below real time,
    # 0.84x while CI ran beside it, so the bound is half the wall time, not the wall time itself) ...
    sim_s = st1["sim_time_s"] - st0["sim_time_s"]
    assert sim_s > 0.5 * wall, (st0, st1, wall)
    # ... and kept publishing ~60 frames per simulated second, while this client took 6 (the socket's buffers hold
    # the rest, bounded)
    assert st1["frames"] - st0["frames"] > 50 * sim_s
    assert [f.seq for f in seen] == sorted(f.seq for f in seen)
    assert rss1 - rss0 < 5_000, (rss0, rss1)  # no queue grows in the server (kB)
    httpx.delete(url)


def test_the_recording_round_trips_as_parquet_and_csv(sim: Proc) -> None:
    s = create(sim.url, controller="oracle")
    time.sleep(1.0)
    status = httpx.get(f"{sim.url}/v1/sessions/{s['id']}").json()
    tables = {}
    for fmt in ("parquet", "csv"):
        r = httpx.get(f"{sim.url}/v1/sessions/{s['id']}/recording", params={"format": fmt}, timeout=30)
        assert r.status_code == 200
        tables[fmt] = read_recording(r.content, fmt)
    for table in tables.values():
        assert table.columns == recording_columns(MUSCLES)
        assert table.rows >= round(status["sim_time_s"] * 100)
    assert httpx.get(f"{sim.url}/v1/sessions/{s['id']}/recording", params={"format": "xls"}).status_code == 422
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


def test_losing_the_inference_api_falls_back_with_a_notice_and_recovers(
    sim: Proc, inference: Proc, models: ModelSet, tmp_path: Path
) -> None:
    s = create(sim.url, controller="sda")
    with open_stream(sim.ws, s) as ws:
        next_of(ws, "scene")
        f = next_of(ws, "frame")
        assert f.controller.active == "sda" and not f.controller.fallback and f.controller.kind == "api"
        inference.stop()
        notice = next_of(ws, "notice", timeout=5)
        assert notice.level == "warning" and "reflex" in notice.message
        f = next_of(ws, "frame")
        assert f.controller.fallback and f.controller.active == "reflex" and f.controller.reason
        url = f"{sim.url}/v1/sessions/{s['id']}"
        t0 = httpx.get(url).json()["sim_time_s"]
        time.sleep(1.0)
        status = httpx.get(url).json()
        assert status["sim_time_s"] - t0 > 0.8 and status["controller"]["fallback"]  # kept running on the reflex
        back = start_inference(models.registry, tmp_path / "serve2.log", port=inference.port)
        inference.proc = back.proc
        notice = next_of(ws, "notice", timeout=15)
        assert notice.level == "info" and "back" in notice.message
        assert httpx.get(url).json()["controller"]["active"] == "sda"
        f = next_of(ws, "frame")
        while f.controller.fallback:  # frames buffered before the recovery
            f = next_of(ws, "frame")
        assert f.controller.active == "sda" and f.controller.kind == "api"
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


def test_prod_requires_the_token(tmp_path: Path) -> None:
    token = "t" * 24
    p = start_sim(
        tmp_path / "prod.log", "--runner", "thread", env={"NECKHEAD_ENV": "prod", "NECKHEAD_SIM_TOKEN": token}
    )
    try:
        assert httpx.get(f"{p.url}/v1/health/live").status_code == 200
        assert httpx.post(f"{p.url}/v1/sessions", json={}).status_code == 401
        auth = {"Authorization": f"Bearer {token}"}
        r = httpx.post(f"{p.url}/v1/sessions", json={}, headers=auth, timeout=60)
        assert r.status_code == 201
        s = r.json()
        with pytest.raises(Exception), open_stream(p.ws, s) as ws:  # noqa: B017 - refused at the handshake
            recv(ws)
        with open_stream(p.ws, {"stream": s["stream"] + f"?token={token}"}) as ws:
            assert next_of(ws, "scene").session_id == s["id"]
    finally:
        p.stop()
    bad = subprocess.run(
        [sys.executable, "-m", "neckhead.simulation.service", "--port", "1"],
        env={"NECKHEAD_ENV": "prod", "PATH": "/usr/bin"},
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "NECKHEAD_SIM_TOKEN" in bad.stdout


def test_the_python_client_example_runs(sim: Proc) -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "sim_client_example.py"), "--url", sim.url],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "scene: neck72" in out.stdout and "10 frames" in out.stdout and "target moved" in out.stdout
