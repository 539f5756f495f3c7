"""`neckhead up` end to end: the whole stack from one command behind nginx, on a private Redis and a temp registry;
every route through the one origin, a session's Scene and frames over the proxied WebSocket; SIGTERM stops it all
(exit 0, no process left: the tree read from /proc); bad input is one error line before anything starts."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from farm_helpers import RedisServer
from stack_helpers import ROOT, Up, alive, clean_env, descendants, up_args

from neckhead.stack.supervisor import free_port

pytestmark = pytest.mark.slow

SERVICES = ("datagen", "train", "inference-1", "inference-2", "inference-lb", "sim", "console", "web")


def test_up_serves_the_stack_behind_one_origin_and_stops_clean(
    tmp_path: Path, registry: Path, private_redis: RedisServer
) -> None:
    from websockets.sync.client import connect

    from neckhead.simulation.wire import sim_pb2 as pb

    port = free_port()
    env = clean_env(NECKHEAD_BROKER_URL=private_redis.url, NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S="10")
    up = Up(up_args(tmp_path, registry, port), env, ROOT)
    try:
        up.wait_for("(Ctrl-C stops)", 150.0)
        for name in SERVICES:  # one line per service, with its URL for the servers
            line = next((x for x in up.lines if x.startswith("[up]") and f" {name} " in x and "ready in" in x), None)
            assert line is not None, f"no ready line for {name}:\n{up.log()}"
        tree = descendants(up.proc.pid)
        state = json.loads((tmp_path / "state" / "state.json").read_text())
        assert state["state"] == "ready" and state["broker"] == private_redis.url
        assert {s for s, v in state["services"].items() if v["pid"] in tree} == set(SERVICES)
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=10.0, follow_redirects=True) as http:
            viewer = http.get("/")
            assert viewer.status_code == 200 and "<html" in viewer.text.lower()
            assert viewer.url.params.get("api") == "/api/sim", viewer.url  # the page finds the sim API under /api/sim
            console = http.get("/console")
            assert console.status_code == 200 and "<html" in console.text.lower()
            assert console.url.params.get("api") == "/api/console"
            assert http.get("/api/inference/v2/health/ready").status_code == 200
            health = http.get("/api/console/v1/health")
            assert health.status_code == 200, health.text
            models = http.get("/api/inference/v1/models").json()
            assert [m["name"] for m in models["models"]] == ["sda-tiny"]
            session = http.post("/api/sim/v1/sessions", json={"controller": "sda"})
            assert session.status_code == 201, session.text
            sid = session.json()["id"]
        with connect(f"ws://127.0.0.1:{port}/api/sim/v1/sessions/{sid}/stream", max_size=None, open_timeout=10) as ws:
            first = pb.ServerMessage.FromString(ws.recv(timeout=10, decode=False))
            assert first.WhichOneof("kind") == "scene" and len(first.scene.bodies) > 0
            frames: list[pb.Frame] = []
            while len(frames) < 30:
                msg = pb.ServerMessage.FromString(ws.recv(timeout=10, decode=False))
                if msg.WhichOneof("kind") == "frame":
                    frames.append(msg.frame)
        assert frames[-1].sim_time_s > frames[0].sim_time_s
        assert frames[-1].controller.active == "sda" and not frames[-1].controller.fallback
        assert any(line.startswith("[inference-1]") for line in up.lines)  # logs prefixed per service
        tree = descendants(up.proc.pid)
        assert len(tree) >= len(SERVICES)
        code = up.stop()
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
    left = sorted(p for p in tree if alive(p))
    assert not left, f"processes left behind: {left}\n{up.log()}"
    assert code == 0, up.log()
    stops = [x for x in up.lines if x.startswith("[up]") and "stopping " in x and "(pid " in x]
    assert [x.split("stopping ")[1].split()[0] for x in stops] == list(reversed(SERVICES))
    assert "nothing left running" in up.lines[-1]


def _run_up(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "neckhead.cli", "up", *args],
        env=env,
        cwd=ROOT,
        text=True,
        capture_output=True,
        timeout=60,
    )


def test_bad_input_is_one_error_line_before_anything_starts(tmp_path: Path, registry: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        cases = {
            "port in use": (up_args(tmp_path, registry, taken), clean_env(), f"127.0.0.1:{taken} is in use"),
            "broker down": (
                up_args(tmp_path, registry, free_port()),
                clean_env(NECKHEAD_BROKER_URL=f"redis://127.0.0.1:{free_port()}/0"),
                "no Redis answers",
            ),
            "--broker down": (
                up_args(tmp_path, registry, free_port(), "--broker", f"redis://127.0.0.1:{free_port()}/0"),
                clean_env(),
                "--broker: no Redis answers",
            ),
            "bad replica count": (
                up_args(tmp_path, registry, free_port()),
                clean_env(NECKHEAD_UP_INFERENCE_REPLICAS="0"),
                "NECKHEAD_UP_INFERENCE_REPLICAS: need 1 to 8, got 0",
            ),
            "no nginx": (
                up_args(tmp_path, registry, free_port()),
                clean_env(NECKHEAD_NGINX=str(tmp_path / "nope")),
                "nginx-light",
            ),
        }
        for label, (args, env, expected) in cases.items():
            t = time.monotonic()
            r = _run_up(args, env)
            lines = [x for x in r.stderr.splitlines() if x.strip()]
            assert r.returncode == 2, (label, r.stdout, r.stderr)
            assert len(lines) == 1 and lines[0].startswith("neckhead: error: ") and expected in lines[0], (label, lines)
            assert r.stdout == "", (label, r.stdout)  # nothing started, nothing said
            assert time.monotonic() - t < 30
    assert not (tmp_path / "state").exists()
