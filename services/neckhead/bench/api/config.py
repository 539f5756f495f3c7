"""The API bench's settings, targets and error."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from neckhead.errors import NeckheadError


class ApiBenchError(NeckheadError, RuntimeError):
    """The benchmark could not run: the server did not start or become ready, or the load generator failed."""


TARGETS = {"batch1_p50_ms": 1.0, "batch1_p99_ms": 3.0, "max_rps": 2000.0, "batch256_states_per_s": 100_000.0}


@dataclass(frozen=True)
class ApiBenchConfig:
    model: str
    registry: Path | None = None
    duration_s: float = 5.0
    """Length of each measured phase (the open loop at `rate` runs twice this)."""
    max_requests: int = 50_000
    """Cap on the requests of each phase."""
    rate: float = 500.0
    sustained_rate: float = 2000.0
    connections: tuple[int, ...] = (1, 2, 4, 8)
    big_batch: int = 256
    big_batch_connections: int = 2
    pin: bool = True
    busy_poll: bool = True
    """The generator polls its sockets instead of sleeping (its own core): see `_busy_poll`. One closed-loop phase
    also runs with a sleeping generator, for comparison."""
    two_thread_server: bool = True
    access_log: bool = True
    server_log: Path | None = None
    plot: Path | None = None
    extra_env: dict[str, str] = field(default_factory=dict)
    repeat: int = 1
    """Runs of the measured phases in one invocation: the headline figures are the median over them (pass/fail
    on the median), with their spread."""

    def __post_init__(self) -> None:
        if self.repeat < 1:
            raise ValueError(f"repeat must be at least 1, got {self.repeat}")
