"""A real `neckhead console` (embedded broker): a browser reconnecting to GET /v1/events with Last-Event-ID gets the
events it missed while away, in order, before the live ones; an id from another console process gets a reset."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from svc_helpers import Proc, clean_env, free_port, wait_for

Frame = tuple[str | None, str, dict[str, Any]]


def _frames(url: str, n: int, last_event_id: str | None = None) -> list[Frame]:
    """The first n frames other than health (id, event, data), read from a fresh stream."""
    headers = {"Last-Event-ID": last_event_id} if last_event_id else {}
    out: list[Frame] = []
    fields: dict[str, str] = {}
    with httpx.stream("GET", f"{url}/v1/events", headers=headers, timeout=httpx.Timeout(5.0, read=20.0)) as r:
        for line in r.iter_lines():
            if line:
                key, _, value = line.partition(": ")
                fields[key] = value
                continue
            if "data" in fields and fields.get("event") != "health":
                out.append((fields.get("id"), fields["event"], json.loads(fields["data"])))
                if len(out) == n:
                    return out
            fields = {}
    return out


class _Run:
    """A run's progress file, written as the trainer writes it (one JSON line per event, with session and seq)."""

    def __init__(self, path: Path) -> None:
        self.path, self.seq = path, 0

    def emit(self) -> int:
        with open(self.path, "a") as fh:
            fh.write(json.dumps({"run": "r1", "session": "s1", "seq": self.seq, "event": "epoch", "loss": 1.0}) + "\n")
        self.seq += 1
        return self.seq - 1


@pytest.fixture
def console(tmp_path: Path) -> Iterator[tuple[str, _Run]]:
    run_dir = tmp_path / "runs" / "r1"
    run_dir.mkdir(parents=True)
    (run_dir / "progress.jsonl").touch()
    port = free_port()
    env = clean_env(
        NECKHEAD_EMBEDDED_DIR=str(tmp_path / "emb"),
        NECKHEAD_RUNS_ROOT=str(tmp_path / "runs"),
        NECKHEAD_DATA_ROOT=str(tmp_path / "data"),
        NECKHEAD_REGISTRY_DIR=str(tmp_path / "registry"),
        NECKHEAD_STATE_DIR=str(tmp_path / "state"),
        NECKHEAD_POLL_S="0.1",
    )
    proc = Proc(["console", "--port", str(port)], env, tmp_path / "console.log")
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: httpx.get(f"{url}/v1/health", timeout=1).status_code == 200, 60, "the console")
        yield url, _Run(run_dir / "progress.jsonl")
    finally:
        proc.stop()


def _pushed(url: str) -> int:
    return int(httpx.get(f"{url}/v1/health", timeout=2).json()["last_event_id"].split(".")[1])


def test_a_reconnect_with_last_event_id_gets_the_missed_events_in_order_then_live_ones(
    console: tuple[str, _Run],
) -> None:
    url, run = console
    wait_for(lambda: run.emit() is not None and _pushed(url) > 0, 30, "the hub tailing the run's file", poll_s=0.5)
    wait_for(lambda: _pushed(url) == run.seq, 20, "every event written so far pushed (the file predates the console)")
    seen, first = _pushed(url), run.seq
    for _ in range(4):
        run.emit()
    wait_for(lambda: _pushed(url) >= seen + 4, 20, "four more events pushed")
    away = [run.emit() for _ in range(3)]  # while no client is connected
    wait_for(lambda: _pushed(url) >= seen + 7, 20, "the events sent while away")
    boot = httpx.get(f"{url}/v1/health", timeout=2).json()["last_event_id"].split(".")[0]
    frames = _frames(url, 7, last_event_id=f"{boot}.{seen}")
    assert [f[1] for f in frames] == ["train"] * 7
    assert [f[2]["seq"] for f in frames] == [*range(first, first + 4), *away]
    assert [f[0] for f in frames] == [f"{boot}.{seen + i}" for i in range(1, 8)]


def test_an_id_from_another_console_process_gets_a_reset(console: tuple[str, _Run]) -> None:
    url, _ = console
    ((_, kind, data),) = _frames(url, 1, last_event_id="0123abcd.5")
    assert kind == "reset" and data["reason"] == "restarted"
