"""The console hub's Last-Event-ID replay: a reconnecting browser gets exactly the frames it missed, in order; one
whose gap is older than the buffer, or that comes from another console process, gets one reset frame."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from neckhead.console.hub import Hub
from neckhead.console.settings import ConsoleSettings


def _hub(tmp_path: Path, replay: int = 10) -> Hub:
    settings = ConsoleSettings(
        broker_url=None, embedded_dir=tmp_path / "emb", state_dir=tmp_path / "state", sse_replay=replay
    )
    return Hub(settings, lambda: [], lambda: [], lambda: {})


def _parse(frame: str) -> tuple[str | None, str, dict[str, Any]]:
    fields = dict(line.split(": ", 1) for line in frame.strip().splitlines())
    return fields.get("id"), fields["event"], json.loads(fields["data"])


def _send(hub: Hub, n: int) -> list[str]:
    """Broadcast n train events; the ids the hub gave them."""
    sub = hub.subscribe()
    for i in range(n):
        hub.broadcast("train", {"i": i})
    ids = []
    while not sub.queue.empty():
        frame = sub.queue.get_nowait()
        assert frame is not None
        ids.append(_parse(frame)[0])
    hub.unsubscribe(sub)
    return [i for i in ids if i is not None]


def test_a_reconnect_with_last_event_id_gets_exactly_the_frames_it_missed_in_order(tmp_path: Path) -> None:
    hub = _hub(tmp_path)
    ids = _send(hub, 8)
    sub = hub.subscribe(ids[2])
    assert [_parse(f)[2]["i"] for f in sub.backlog] == [3, 4, 5, 6, 7]
    assert [_parse(f)[0] for f in sub.backlog] == ids[3:]


def test_a_reconnect_that_missed_nothing_gets_no_backlog(tmp_path: Path) -> None:
    hub = _hub(tmp_path)
    ids = _send(hub, 3)
    assert hub.subscribe(ids[-1]).backlog == []


def test_a_gap_older_than_the_buffer_gets_one_reset_saying_how_much_is_lost(tmp_path: Path) -> None:
    hub = _hub(tmp_path, replay=4)
    ids = _send(hub, 10)  # the buffer holds 7..10; the client saw up to 2 and missed 3..10
    (frame,) = hub.subscribe(ids[1]).backlog
    event_id, kind, data = _parse(frame)
    assert kind == "reset"
    assert data["reason"] == "gap" and data["missed"] == 4 and data["buffer"] == 4
    assert event_id == ids[-1], "the reset's id places the client at now"


def test_the_oldest_buffered_frame_is_still_replayed_at_the_buffers_edge(tmp_path: Path) -> None:
    hub = _hub(tmp_path, replay=4)
    ids = _send(hub, 10)
    assert [_parse(f)[0] for f in hub.subscribe(ids[5]).backlog] == ids[6:]


def test_an_id_from_another_console_process_gets_a_reset_not_someone_elses_frames(tmp_path: Path) -> None:
    earlier = _hub(tmp_path)
    old_ids = _send(earlier, 5)
    hub = _hub(tmp_path)  # the console restarted: ids begin again under a new prefix
    _send(hub, 20)
    for stale in (old_ids[1], "garbage", "x.y"):
        (frame,) = hub.subscribe(stale).backlog
        assert _parse(frame)[1:] == ("reset", {**_parse(frame)[2], "reason": "restarted"})
