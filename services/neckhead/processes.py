"""Child processes that never outlive the process that started them (stdlib only): the stack's supervisor, the
benches and the tests start servers and workers with `preexec_fn=die_with_parent`, so a supervisor or a test run
that is killed leaves no server behind to hold a port and the CPU. `spawn` does the same from any thread: the kernel
signals the child when the *thread* that forked it exits, so a server (re)started by a chaos test's short-lived
thread is forked on one long-lived thread instead."""

from __future__ import annotations

import ctypes
import signal
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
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


_spawner: ThreadPoolExecutor | None = None
_spawner_lock = threading.Lock()


def _spawner_thread() -> ThreadPoolExecutor:
    global _spawner
    with _spawner_lock:
        if _spawner is None:
            _spawner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="neckhead-spawner")
        return _spawner


def spawn(args: list[str], **popen_kwargs: Any) -> subprocess.Popen[bytes]:
    """`subprocess.Popen(args, preexec_fn=die_with_parent, ...)` whose child outlives the calling thread but not
    the process: off the main thread it forks on one long-lived spawner thread (a worker thread of an idle
    single-thread executor lives until the interpreter exits)."""

    def start() -> subprocess.Popen[bytes]:
        return subprocess.Popen(args, preexec_fn=die_with_parent, **popen_kwargs)

    if threading.current_thread() is threading.main_thread():
        return start()
    return _spawner_thread().submit(start).result()
