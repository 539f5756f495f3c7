"""Redis as compose and Kubernetes run it (infra/redis.conf + infra/redis-entrypoint.sh, on a private port): no
access without credentials, no admin commands for the app's ACL user, a weak password refused at start, and the
farm working end to end as that user (a tiny dataset through a real Celery worker)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import redis

from neckhead.ports import free_port

ROOT = Path(__file__).resolve().parents[3]
NECKHEAD = Path(sys.executable).with_name("neckhead")
PASSWORD = "0123456789abcdef0123456789abcdef"


def _start(tmp: Path, password: str) -> tuple[subprocess.Popen[bytes], int]:
    if shutil.which("redis-server") is None:
        pytest.fail("redis-server not found: install Debian's redis-server", pytrace=False)
    conf = tmp / "redis.conf"
    conf.write_text((ROOT / "infra/redis.conf").read_text().replace("dir /data", f"dir {tmp}"))
    port = free_port()
    env = {
        **os.environ,
        "NECKHEAD_REDIS_PASSWORD": password,
        "NECKHEAD_REDIS_ACL_DIR": str(tmp / "acl"),
        "NECKHEAD_REDIS_CONF": str(conf),
    }
    proc = subprocess.Popen(
        ["sh", str(ROOT / "infra/redis-entrypoint.sh"), "--port", str(port), "--bind", "127.0.0.1"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    return proc, port


@pytest.fixture
def server(tmp_path: Path) -> Iterator[int]:
    proc, port = _start(tmp_path, PASSWORD)
    client = redis.Redis(port=port, username="neckhead", password=PASSWORD, socket_connect_timeout=0.2)
    deadline = time.monotonic() + 10
    while True:
        try:
            client.ping()
            break
        except redis.ConnectionError:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise
            time.sleep(0.05)
    yield port
    proc.kill()
    proc.wait(10)


def test_no_access_without_credentials_and_no_admin_commands(server: int) -> None:
    with pytest.raises(redis.AuthenticationError):
        redis.Redis(port=server).ping()
    with pytest.raises(redis.AuthenticationError):
        redis.Redis(port=server, username="neckhead", password="wrong-password-wrong").ping()
    app = redis.Redis(port=server, username="neckhead", password=PASSWORD)
    assert app.ping() and app.rpush("q", "x") == 1 and app.llen("q") == 1
    for command in (("CONFIG", "GET", "dir"), ("FLUSHALL",), ("KEYS", "*"), ("ACL", "LIST"), ("SHUTDOWN",)):
        with pytest.raises(redis.exceptions.NoPermissionError):
            app.execute_command(*command)
    assert app.info("persistence")["aof_enabled"] == 1


def test_a_weak_or_missing_password_is_refused_at_start(tmp_path: Path) -> None:
    for password in ("", "short"):
        proc, _ = _start(tmp_path, password)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 1 and b"at least 16 random characters" in err


def test_the_farm_runs_as_the_acl_user(server: int, tmp_path: Path) -> None:
    url = f"redis://neckhead:{PASSWORD}@127.0.0.1:{server}/0"
    env = {**os.environ, "NECKHEAD_ENV": "test"}
    proc = subprocess.run(
        [
            str(NECKHEAD),
            "datagen",
            "--grid",
            "tiny",
            "--out",
            str(tmp_path / "ds"),
            "--broker",
            url,
            "--workers",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("complete: 11/11 shards")
    assert PASSWORD not in proc.stdout  # the summary redacts it
