"""Child processes that never outlive the process that started them (stdlib only): the stack's supervisor, the
benches and the tests start servers and workers with `preexec_fn=die_with_parent`, so a supervisor or a test run
that is killed leaves no server behind to hold a port and the CPU."""

from __future__ import annotations

import ctypes
import signal
from typing import Any

_PR_SET_PDEATHSIG = 1
try:
    _prctl: Any = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux: nothing to arm
    _prctl = None


def die_with_parent() -> None:
    """In a child before exec: have the kernel SIGTERM it when the thread that started it exits (Linux's
    PR_SET_PDEATHSIG; a no-op elsewhere)."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
