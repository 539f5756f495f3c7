"""The tests' S3 server: `neckhead.bench.moto_server` (moto in server mode on a free loopback port), a missing
moto_server failing the test with one line. Used by the storage tests and the stack's (`neckhead up` on an S3
registry)."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.bench import moto_server
from neckhead.bench.moto_server import aws_env

__all__ = ["MotoServer", "aws_env"]


class MotoServer(moto_server.MotoServer):
    def __init__(self, workdir: Path, authenticate: bool = False) -> None:
        try:
            super().__init__(workdir, authenticate=authenticate)
        except moto_server.MotoError as exc:
            pytest.fail(str(exc), pytrace=False)
