"""The supervisor core (neckhead.stack.supervisor) on small Python children: start in order with probes, a failed
start stops what started (reverse order), crash restarts with backoff, stop leaves no group member behind (even a
grandchild, even a child that ignores SIGTERM), prefixed logs with progress bars thinned; standard library only;
the generated nginx config passes `nginx -t`."""

from __future__ import annotations

import ast
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stack_helpers import alive

from neckhead.stack import nginx as nginx_conf
from neckhead.stack import supervisor as sup_module
from neckhead.stack.supervisor import Backoff, ServiceSpec, StartError, Supervisor, free_port, http_probe, tcp_probe

PY = sys.executable


def _server(port: int, extra: str = "") -> list[str]:
    """A tiny HTTP server answering 200 on any GET."""
    code = (
        "import http.server, sys\n" + extra + "\n"
        "class H(http.server.BaseHTTPRequestHandler):\n"
        "    def do_GET(self):\n"
        "        self.send_response(200); self.end_headers(); self.wfile.write(b'ok')\n"
        "    def log_message(self, *a): pass\n"
        f"print('listening', flush=True)\nhttp.server.HTTPServer(('127.0.0.1', {port}), H).serve_forever()\n"
    )
    return [PY, "-c", code]


def test_start_in_order_prefix_logs_and_stop_in_reverse(tmp_path: Path) -> None:
    out = io.StringIO()
    p1, p2 = free_port(), free_port()
    specs = [
        ServiceSpec("first", _server(p1), probe=http_probe(f"http://127.0.0.1:{p1}/"), url=f"http://:{p1}"),
        ServiceSpec(
            "second",
            [PY, "-c", "import time\nprint('a\\rb\\rc', flush=True)\nprint('ready now', flush=True)\ntime.sleep(60)"],
            ready_line=r"^ready now$",
        ),
        ServiceSpec("third", _server(p2), probe=tcp_probe("127.0.0.1", p2)),
    ]
    sup = Supervisor(specs, out, poll_s=0.05)
    sup.start()
    pids = [sup.pid(s.name) for s in specs]
    assert all(p is not None and alive(p) for p in pids)
    assert [e.service for e in sup.events if e.kind == "ready"] == ["first", "second", "third"]
    codes = sup.stop()
    assert list(codes) == ["third", "second", "first"]
    assert not any(alive(p) for p in pids if p is not None)
    text = out.getvalue()
    assert "[first]  listening" in text and "[second] ready now" in text
    assert "[up]     first  ready in" in text.replace("  ", "  ")
    assert text.count("[second]") <= 3  # 'a\rb\rc' redrawn in place: not one line per redraw


def test_a_failed_start_stops_what_started(tmp_path: Path) -> None:
    out = io.StringIO()
    port = free_port()
    specs = [
        ServiceSpec("ok", _server(port), probe=tcp_probe("127.0.0.1", port)),
        ServiceSpec("broken", [PY, "-c", "import sys; print('bad config'); sys.exit(3)"], ready_line="never"),
    ]
    sup = Supervisor(specs, out, poll_s=0.05)
    with pytest.raises(StartError, match=r"broken exited with code 3 before it was ready: bad config"):
        sup.start()
    first = next(e.pid for e in sup.events if e.service == "ok" and e.pid is not None)
    assert not alive(first)
    with pytest.raises(StartError, match=r"not ready within 0\.5 s"):
        Supervisor(
            [ServiceSpec("slow", [PY, "-c", "import time; time.sleep(30)"], ready_line="x", ready_timeout_s=0.5)],
            out,
            poll_s=0.05,
        ).start()


def test_stop_kills_the_whole_group_and_a_child_that_ignores_sigterm() -> None:
    grandchild = (
        "import subprocess, sys, time, signal\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "p = subprocess.Popen([sys.executable, '-c', 'import time, signal; "
        "signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(60)'])\n"
        "print('child', p.pid, flush=True)\ntime.sleep(60)\n"
    )
    out = io.StringIO()
    sup = Supervisor(
        [ServiceSpec("stubborn", [PY, "-c", grandchild], ready_line=r"^child \d+$", stop_timeout_s=0.5)],
        out,
        poll_s=0.05,
    )
    sup.start()
    leader = sup.pid("stubborn")
    assert leader is not None
    child = int(next(x for x in out.getvalue().splitlines() if "child " in x).split()[-1])
    t = time.monotonic()
    sup.stop()
    assert time.monotonic() - t < 10
    assert not alive(leader) and not alive(child)


def test_a_crash_is_restarted_with_backoff() -> None:
    out = io.StringIO()
    port = free_port()
    sup = Supervisor(
        [ServiceSpec("api", _server(port), probe=http_probe(f"http://127.0.0.1:{port}/"))],
        out,
        backoff=Backoff(initial_s=0.3, factor=2.0, max_s=1.0, stable_s=60.0),
        poll_s=0.05,
    )
    sup.start()
    for n in (1, 2):
        pid = sup.pid("api")
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not (sup.restarts()["api"] == n and sup.services["api"].ready):
            sup.check_once()
            time.sleep(0.05)
        assert sup.restarts()["api"] == n and sup.services["api"].ready, out.getvalue()
        assert sup.pid("api") != pid
    assert "restarting in 0.3 s (restart 1)" in out.getvalue()
    assert "restarting in 0.6 s (restart 2)" in out.getvalue()
    assert Backoff().delay(1) == 1.0 and Backoff().delay(3) == 4.0 and Backoff().delay(10) == 30.0
    sup.stop()


def test_run_once_returns_the_exit_code() -> None:
    out = io.StringIO()
    sup = Supervisor([], out)
    assert sup.run_once(ServiceSpec("step", [PY, "-c", "print('done'); raise SystemExit(4)"])) == 4
    assert "[step] done" in out.getvalue()


STDLIB_ONLY_NECKHEAD = {"neckhead.processes", "neckhead.ports"}
"""neckhead modules the supervisor may import: each is itself checked to import the standard library only."""


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    return names | {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}


def test_the_core_imports_the_standard_library_only() -> None:
    package = Path(str(sup_module.__file__)).parents[1]
    for path in [Path(str(sup_module.__file__)), Path(str(nginx_conf.__file__))]:
        names = _imports(path)
        ours = {n for n in names if n.split(".")[0] == "neckhead"}
        assert ours <= STDLIB_ONLY_NECKHEAD, (path.name, ours)
        for module in ours:
            names |= _imports(package / (module.split(".", 1)[1] + ".py"))
        top = {n.split(".")[0] for n in names if n.split(".")[0] != "neckhead"}
        assert top <= set(sys.stdlib_module_names) | {"__future__"}, (path.name, top)


def test_the_generated_nginx_config_is_valid(tmp_path: Path) -> None:
    exe = nginx_conf.find_nginx()
    if exe is None:
        pytest.fail(f"nginx is not installed: {nginx_conf.INSTALL_HINT}", pytrace=False)
    prefix = tmp_path / "nginx"
    web = tmp_path / "web"
    (web / "console").mkdir(parents=True)
    conf = nginx_conf.write_prefix(
        prefix,
        nginx_conf.render_config(
            listen_host="127.0.0.1",
            port=free_port(),
            web_dir=web,
            prefix=prefix,
            up=nginx_conf.Upstreams(sim=free_port(), console=free_port(), inference=(free_port(), free_port())),
            user="root" if os.geteuid() == 0 else None,
        ),
    )
    r = subprocess.run([*nginx_conf.nginx_argv(exe, prefix, conf), "-t"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    text = conf.read_text()
    for route in (
        "location /api/sim/",
        "location /api/console/",
        "location /api/inference/",
        "proxy_buffering off",
        "proxy_set_header Upgrade $http_upgrade",
        "return 302 /?api=/api/sim",
    ):
        assert route in text


def test_the_generated_inference_balancer_config_is_valid(tmp_path: Path) -> None:
    exe = nginx_conf.find_nginx()
    if exe is None:
        pytest.fail(f"nginx is not installed: {nginx_conf.INSTALL_HINT}", pytrace=False)
    prefix = tmp_path / "lb"
    replicas = (free_port(), free_port())
    conf = nginx_conf.write_prefix(
        prefix,
        nginx_conf.render_lb_config(
            port=free_port(),
            prefix=prefix,
            up=nginx_conf.Upstreams(sim=0, console=0, inference=replicas),
            user="root" if os.geteuid() == 0 else None,
        ),
    )
    r = subprocess.run([*nginx_conf.nginx_argv(exe, prefix, conf), "-t"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    text = conf.read_text()
    for port in replicas:
        assert f"server 127.0.0.1:{port} max_fails=1" in text
    assert "proxy_next_upstream error timeout http_502 http_503 non_idempotent;" in text
    assert "keepalive_timeout 4s;" in text
