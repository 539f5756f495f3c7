"""NECKHEAD_CHAOS_CRASH_SHARDS (fault injection) is honoured only when NECKHEAD_ENV is dev or test: a worker or a
coordinator started with it set in any other environment refuses to start with one `neckhead: error:` line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from neckhead.datagen.settings import DatagenSettings

NECKHEAD = Path(sys.executable).with_name("neckhead")


@pytest.mark.parametrize("env", ["dev", "test"])
def test_the_chaos_knob_is_honoured_in_dev_and_test(env: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_ENV", env)
    assert DatagenSettings(chaos_crash_shards="3,5").crash_shards() == {3, 5}


def test_unset_neckhead_env_is_dev_as_in_every_service(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NECKHEAD_ENV", raising=False)
    settings = DatagenSettings(chaos_crash_shards="3")
    assert settings.deployment_env == "dev" and settings.crash_shards() == {3}
    assert settings.env()["NECKHEAD_ENV"] == "dev"  # local worker processes get the same environment


@pytest.mark.parametrize("env", ["prod", "staging"])
def test_settings_with_the_chaos_knob_outside_dev_and_test_are_refused(
    env: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NECKHEAD_ENV", env)
    with pytest.raises(ValidationError, match=f"only when NECKHEAD_ENV is dev or test .got NECKHEAD_ENV={env}"):
        DatagenSettings(chaos_crash_shards="3")
    assert DatagenSettings().crash_shards() == frozenset()  # without the knob, prod is fine


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(["worker", "--broker", "embedded"], id="worker"),
        pytest.param(["worker", "--check"], id="worker-check"),
        pytest.param(["datagen", "--grid", "tiny", "--out", "{tmp}/ds", "--workers", "0"], id="coordinator"),
    ],
)
def test_a_worker_or_coordinator_with_the_knob_in_prod_refuses_to_start(argv: list[str], tmp_path: Path) -> None:
    if not NECKHEAD.is_file():
        pytest.fail(f"no console script at {NECKHEAD}: run `make setup`", pytrace=False)
    env = {
        **os.environ,
        "NECKHEAD_ENV": "prod",
        "NECKHEAD_CHAOS_CRASH_SHARDS": "3",
        "NECKHEAD_EMBEDDED_DIR": str(tmp_path / "embedded"),
    }
    env.pop("NECKHEAD_BROKER_URL", None)
    proc = subprocess.run(
        [str(NECKHEAD), *(a.format(tmp=tmp_path) for a in argv)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env=env,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("neckhead: error: "), proc.stderr
    assert "NECKHEAD_CHAOS_CRASH_SHARDS" in lines[0] and "NECKHEAD_ENV=prod" in lines[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "ds").exists()
