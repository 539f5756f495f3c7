"""The coordinator's notices (a re-enqueue, a restarted worker) go to stderr: stdout is `datagen --json`'s report."""

from __future__ import annotations

import json

import pytest
from tqdm import tqdm  # type: ignore[import-untyped]

from neckhead.datagen.coordinator import _Follow


def test_a_notice_goes_to_stderr_and_leaves_the_json_report_parseable(capsys: pytest.CaptureFixture[str]) -> None:
    follow = _Follow.__new__(_Follow)  # only the bar matters to a notice
    follow.bar = tqdm(total=1, disable=True)
    follow._note("1 shard(s) neither queued, running nor committed for 5 s: re-enqueued")
    print(json.dumps({"status": "complete"}))
    out, err = capsys.readouterr()
    assert json.loads(out) == {"status": "complete"}
    assert "re-enqueued" in err
