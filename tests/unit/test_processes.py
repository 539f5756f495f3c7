"""A child started with `die_with_parent` does not outlive the process that started it: a killed test run or
supervisor leaves no server behind."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

PARENT = textwrap.dedent("""
    import subprocess, sys
    from neckhead.processes import die_with_parent
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # our pipe must close when we exit
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], preexec_fn={preexec}, **quiet)
    print(child.pid, flush=True)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:  # a zombie is gone for our purpose
        return stat.read().split(") ", 1)[1][0] != "Z"


def _orphan_after_parent_exits(preexec: str) -> int:
    parent = subprocess.run([sys.executable, "-c", PARENT.format(preexec=preexec)], capture_output=True, text=True)
    assert parent.returncode == 0, parent.stderr
    return int(parent.stdout.split()[0])


def _gone_within(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_a_child_started_with_die_with_parent_ends_when_its_parent_exits() -> None:
    pid = _orphan_after_parent_exits("die_with_parent")
    assert _gone_within(pid, 5.0), f"child {pid} outlived its parent"


def test_without_it_the_child_outlives_its_parent() -> None:
    pid = _orphan_after_parent_exits("None")
    try:
        assert not _gone_within(pid, 1.0), "the control child died by itself: the test above would prove nothing"
    finally:
        os.kill(pid, 9)


SPAWNING_THREAD = textwrap.dedent("""
    import subprocess, sys, threading, time
    from neckhead.processes import die_with_parent, spawn
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sleeper = [sys.executable, "-c", "import time; time.sleep(60)"]
    children = []
    thread = threading.Thread(target=lambda: children.append({start}))
    thread.start()
    thread.join()  # the thread that asked for the child is gone
    time.sleep(0.5)
    print(children[0].pid, children[0].poll(), flush=True)
""")


def _child_of_a_finished_thread(start: str) -> tuple[int, str]:
    """(pid, its poll() once the thread that started it has exited) from a parent that then exits."""
    parent = subprocess.run([sys.executable, "-c", SPAWNING_THREAD.format(start=start)], capture_output=True, text=True)
    assert parent.returncode == 0, parent.stderr
    pid, status = parent.stdout.split()
    return int(pid), status


def test_a_child_spawned_from_a_short_lived_thread_outlives_that_thread_but_not_the_process() -> None:
    pid, status_after_thread = _child_of_a_finished_thread("spawn(sleeper, **quiet)")
    assert status_after_thread == "None", "the child died with the thread that asked for it"
    assert _gone_within(pid, 5.0), f"child {pid} outlived its parent"


def test_die_with_parent_alone_ends_the_child_with_the_thread_that_started_it() -> None:
    """The kernel's rule `spawn` works around (the control: without it the test above would prove nothing)."""
    _pid, status_after_thread = _child_of_a_finished_thread(
        "subprocess.Popen(sleeper, preexec_fn=die_with_parent, **quiet)"
    )
    assert status_after_thread == str(-15), f"the child outlived its thread: poll() {status_after_thread}"
