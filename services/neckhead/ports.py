"""The one way to pick a free loopback port (stdlib only): servers the tests, benches, demo and stack start."""

from __future__ import annotations

import socket


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on right now on `host` (the OS picks it; a race with another process is possible,
    so callers start their server at once)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port
