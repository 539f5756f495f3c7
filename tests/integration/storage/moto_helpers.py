"""A real S3-compatible server for the tests: moto in server mode (`moto_server`, a process on a free loopback
port), with the environment s3fs and botocore read (AWS_*; the endpoint from AWS_ENDPOINT_URL_S3). Used by the
storage tests and the stack's (`neckhead up` on an S3 registry)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from neckhead.ports import free_port

MOTO = Path(sys.executable).with_name("moto_server")


class MotoServer:
    def __init__(self, workdir: Path, authenticate: bool = False) -> None:
        if not MOTO.is_file():
            pytest.fail(f"no moto_server at {MOTO}: install the dev extra (moto[server])", pytrace=False)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ}
        if authenticate:
            env["INITIAL_NO_AUTH_ACTION_COUNT"] = "0"  # every request checked against moto's IAM (no users: denied)
        self.log = (workdir / f"moto-{self.port}.log").open("wb")
        self.proc = subprocess.Popen(
            [str(MOTO), "-H", "127.0.0.1", "-p", str(self.port)], env=env, stdout=self.log, stderr=subprocess.STDOUT
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"moto_server did not start on port {self.port}")

    def create_bucket(self, bucket: str) -> None:
        import boto3

        boto3.client(
            "s3",
            endpoint_url=self.url,
            region_name="us-east-1",
            aws_access_key_id="testing",
            aws_secret_access_key="testing",
        ).create_bucket(Bucket=bucket)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
        self.log.close()


def aws_env(url: str, key: str = "testing") -> dict[str, str]:
    """The credentials and endpoint of the moto server at `url`, as environment variables (never arguments)."""
    return {
        "AWS_ACCESS_KEY_ID": key,
        "AWS_SECRET_ACCESS_KEY": key,
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL_S3": url,
        "AWS_EC2_METADATA_DISABLED": "true",
    }
