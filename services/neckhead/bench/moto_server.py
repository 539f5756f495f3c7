"""A real S3-compatible server on this machine: moto in server mode (`moto_server`, from the dev extra) on a free
loopback port, and the environment s3fs and botocore read to reach it (AWS_*; the endpoint from
AWS_ENDPOINT_URL_S3). `neckhead bench s3` and the storage and stack tests run against it; neckhead itself only
ever gets the credentials from the environment."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from neckhead.errors import NeckheadError
from neckhead.ports import free_port
from neckhead.processes import spawn

MOTO = Path(sys.executable).with_name("moto_server")


class MotoError(NeckheadError):
    """No moto_server beside this Python (the dev extra is not installed), or it did not start."""


def aws_env(url: str, key: str = "testing") -> dict[str, str]:
    """The credentials and endpoint of the moto server at `url`, as environment variables (never arguments)."""
    return {
        "AWS_ACCESS_KEY_ID": key,
        "AWS_SECRET_ACCESS_KEY": key,
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL_S3": url,
        "AWS_EC2_METADATA_DISABLED": "true",
    }


def stop_process(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int:
    """SIGTERM, then SIGKILL if it is still running after timeout_s; its exit code."""
    proc.terminate()
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(timeout_s)


class MotoServer:
    """moto_server on a free loopback port, its log in `workdir`; `env` is what a client needs. With `authenticate`,
    every request is checked against moto's IAM, where no user exists: any key is refused (bad-credentials tests)."""

    def __init__(self, workdir: Path, authenticate: bool = False) -> None:
        if not MOTO.is_file():
            raise MotoError(f"no moto_server at {MOTO}: install the dev extra (pip install -e '.[dev]')")
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = workdir / f"moto-{self.port}.log"
        env = {**os.environ}
        if authenticate:
            env["INITIAL_NO_AUTH_ACTION_COUNT"] = "0"
        self.log = self.log_path.open("wb")
        self.proc = spawn(
            [str(MOTO), "-H", "127.0.0.1", "-p", str(self.port)], env=env, stdout=self.log, stderr=subprocess.STDOUT
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and self.proc.poll() is None:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.1)
        self.stop()
        raise MotoError(f"moto_server did not start on port {self.port} (log {self.log_path})")

    @property
    def env(self) -> dict[str, str]:
        return aws_env(self.url)

    def create_bucket(self, bucket: str) -> None:
        """A new bucket (neckhead itself never creates one)."""
        import fsspec

        fs = fsspec.filesystem(
            "s3",
            key="testing",
            secret="testing",
            endpoint_url=self.url,
            skip_instance_cache=True,
        )
        fs.mkdir(bucket)

    def stop(self) -> None:
        stop_process(self.proc)
        self.log.close()
