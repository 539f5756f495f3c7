"""`neckhead bench stream --out stream.json`: the simulation service under load, on this machine, against a real
`neckhead serve` and a real sim service (subprocesses).

Measured, for 1, 2 and 4 concurrent sessions, with the SdA through the inference API and in-process ONNX:
per-session real-time factor (paced; and unpaced headroom of one session), frames delivered per second per client,
bytes per frame, command-to-frame latency (a MoveTarget until the first frame with last_command_seq >= it and the
target there; and until the head error starts falling) p50/p95, CPU per session (its worker process). A tiny SdA
is trained when none is given (speed depends on the architecture, not the training). JSON + PNG; acceptance
checks fail when nothing was measured.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.report import check, verdict
from neckhead.ports import free_port

TARGETS = {
    "headroom_1_session_api": 2.0,
    "rtf_4_sessions": 0.98,
    "fps_4_sessions": 55.0,
    "bytes_per_frame": 4096,
    "command_p95_ms": 50.0,
}


def _wait(url: str, proc: subprocess.Popen[bytes], timeout_s: float = 90.0) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{url}: the server exited with {proc.returncode}")
        try:
            if httpx.get(url, timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"{url} not ready within {timeout_s} s")


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()


def train_tiny_sda(work: Path) -> Path:
    """An SdA of the fast preset's size, trained two short epochs on the tiny grid: seconds."""
    from neckhead.bench.tiny_model import SMOKE_TRAINING, tiny_dataset, train_tiny

    return train_tiny(tiny_dataset(work / "data"), work / "sda", recipe=SMOKE_TRAINING)


def _children_cpu_s(pid: int) -> dict[int, float]:
    """utime+stime seconds of every child process of `pid` (the session workers)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out[int(entry.name)] = (int(fields[11]) + int(fields[12])) / tick
    return out


def _client(ws_url: str, duration_s: float, result: dict[str, Any], commands: bool) -> None:
    from websockets.sync.client import connect

    from neckhead.simulation.wire import sim_pb2 as pb

    frames, nbytes = 0, 0
    latencies, falling = [], []
    targets = ([1.0, 0.35, 0.3], [1.0, -0.35, 0.25])
    with connect(ws_url, max_size=None, max_queue=4) as ws:
        ws.recv(timeout=10)  # scene
        t0 = time.monotonic()
        seq, pending, sent_at, want = 0, False, 0.0, targets[0]
        err_at_apply: float | None = None
        fall_pending = False
        next_cmd = t0 + 1.0
        prev_err = 0.0
        while (now := time.monotonic()) - t0 < duration_s:
            if commands and not pending and not fall_pending and now >= next_cmd:
                seq += 1
                want = targets[seq % 2]
                ws.send(pb.ClientMessage(seq=seq, move_target=pb.MoveTarget(position_m=want)).SerializeToString())
                pending, sent_at = True, time.monotonic()
            data = ws.recv(timeout=5)
            assert isinstance(data, bytes)
            msg = pb.ServerMessage.FromString(data)
            if msg.WhichOneof("kind") != "frame":
                continue
            f = msg.frame
            frames += 1
            nbytes += len(data)
            if pending and f.last_command_seq >= seq and np.allclose(list(f.target_m), want, atol=1e-5):
                latencies.append((time.monotonic() - sent_at) * 1e3)
                pending, fall_pending, err_at_apply = False, True, f.head_error_deg
            elif fall_pending and err_at_apply is not None and f.head_error_deg < prev_err:
                falling.append((time.monotonic() - sent_at) * 1e3)
                fall_pending, next_cmd = False, time.monotonic() + 0.7
            prev_err = f.head_error_deg
        wall = time.monotonic() - t0
    result.update(
        {
            "frames": frames,
            "frames_per_s": frames / wall,
            "bytes_per_frame": nbytes / max(frames, 1),
            "command_to_frame_ms": latencies,
            "command_to_falling_error_ms": falling,
        }
    )


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _measure(sim_url: str, sim_pid: int, controller: str, n: int, duration_s: float) -> dict[str, Any]:
    import httpx

    ids = [
        httpx.post(f"{sim_url}/v1/sessions", json={"controller": controller}, timeout=120)
        .raise_for_status()
        .json()["id"]
        for _ in range(n)
    ]
    try:
        time.sleep(1.5)  # settle
        before = {i: httpx.get(f"{sim_url}/v1/sessions/{i}").json() for i in ids}
        cpu0, w0 = _children_cpu_s(sim_pid), time.monotonic()
        results: list[dict[str, Any]] = [{} for _ in ids]
        threads = [
            threading.Thread(target=_client, args=(f"ws{sim_url[4:]}/v1/sessions/{i}/stream", duration_s, r, True))
            for i, r in zip(ids, results, strict=True)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(duration_s + 30)
        wall = time.monotonic() - w0
        after = {i: httpx.get(f"{sim_url}/v1/sessions/{i}").json() for i in ids}
        cpu1 = _children_cpu_s(sim_pid)
    finally:
        for i in ids:
            httpx.delete(f"{sim_url}/v1/sessions/{i}", timeout=30)
    rtf = [(after[i]["sim_time_s"] - before[i]["sim_time_s"]) / wall for i in ids]
    cpu = [(cpu1[p] - cpu0.get(p, 0.0)) / wall for p in cpu1 if p in cpu0]
    lat = [x for r in results for x in r.get("command_to_frame_ms", [])]
    fall = [x for r in results for x in r.get("command_to_falling_error_ms", [])]
    return {
        "controller": controller,
        "sessions": n,
        "wall_s": wall,
        "rtf_per_session": rtf,
        "rtf_min": min(rtf) if rtf else None,
        "fallback_any": any(after[i]["controller"]["fallback"] for i in ids),
        "frames_per_s_per_client": [r.get("frames_per_s") for r in results],
        "fps_min": min((r.get("frames_per_s") or 0.0) for r in results) if results else None,
        "bytes_per_frame": float(np.mean([r["bytes_per_frame"] for r in results if r.get("frames")]))
        if any(r.get("frames") for r in results)
        else None,
        "command_to_frame_ms": {"n": len(lat), "p50": _pct(lat, 50), "p95": _pct(lat, 95)},
        "command_to_falling_error_ms": {"n": len(fall), "p50": _pct(fall, 50), "p95": _pct(fall, 95)},
        "cpu_cores_per_session": cpu,
    }


def _headroom(sim_url: str, controller: str, seconds: float = 4.0) -> float | None:
    import httpx

    sid = (
        httpx.post(f"{sim_url}/v1/sessions", json={"controller": controller}, timeout=120)
        .raise_for_status()
        .json()["id"]
    )
    try:
        time.sleep(1.0)
        a, w0 = httpx.get(f"{sim_url}/v1/sessions/{sid}").json()["sim_time_s"], time.monotonic()
        time.sleep(seconds)
        b, w1 = httpx.get(f"{sim_url}/v1/sessions/{sid}").json()["sim_time_s"], time.monotonic()
    finally:
        httpx.delete(f"{sim_url}/v1/sessions/{sid}", timeout=30)
    return float((b - a) / (w1 - w0))


def _start_sim(controllers: dict[str, str], *extra: str, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    cmd = [
        sys.executable,
        "-m",
        "neckhead.simulation.service",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--controllers",
        json.dumps(controllers),
        "--max-sessions",
        "4",
        *extra,
    ]
    with log.open("ab") as fh:
        proc = subprocess.Popen(cmd, env=env, stdout=fh, stderr=fh)
    url = f"http://127.0.0.1:{port}"
    _wait(url + "/v1/health/live", proc)
    return proc, url


def run_stream_bench(
    out: Path,
    *,
    sessions: tuple[int, ...] = (1, 2, 4),
    duration_s: float = 8.0,
    model_dir: Path | None = None,
    work: Path | None = None,
) -> dict[str, Any]:
    from neckhead.modelcard.registry import Registry

    tmp = tempfile.TemporaryDirectory(prefix="bench-stream-")
    root = work or Path(tmp.name)
    root.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    model_dir = model_dir or train_tiny_sda(root)
    reg_dir = root / "registry"
    Registry(reg_dir).register(model_dir, "sda-bench")
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", "NECKHEAD_ACCESS_LOG": "false"})
    with (root / "serve.log").open("ab") as fh:
        serve = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "neckhead.cli",
                "serve",
                "--registry",
                str(reg_dir),
                "--port",
                str(port),
                "--host",
                "127.0.0.1",
                "--model",
                "sda-bench",
            ],
            env=env,
            stdout=fh,
            stderr=fh,
        )
    api = f"http://127.0.0.1:{port}/sda-bench"
    controllers = {"sda_api": api, "sda_onnx": str(model_dir)}
    rows: list[dict[str, Any]] = []
    headroom: dict[str, float | None] = {}
    try:
        _wait(f"http://127.0.0.1:{port}/v2/health/ready", serve)
        unpaced, url = _start_sim(controllers, "--unpaced", log=root / "sim-unpaced.log")
        try:
            for c in ("sda_api", "sda_onnx"):
                headroom[c] = _headroom(url, c)
                print(f"headroom {c}: {headroom[c]:.2f}x real time (one session, unpaced)", flush=True)
        finally:
            _stop(unpaced)
        sim, url = _start_sim(controllers, log=root / "sim.log")
        try:
            for n in sessions:
                for c in ("sda_api", "sda_onnx"):
                    row = _measure(url, sim.pid, c, n, duration_s)
                    rows.append(row)
                    print(
                        f"{c:9} x{n}: RTF min {row['rtf_min']:.3f}, fps min {row['fps_min']:.1f}, "
                        f"{row['bytes_per_frame']:.0f} B/frame, cmd p95 {row['command_to_frame_ms']['p95']} ms, "
                        f"CPU/session {np.round(row['cpu_cores_per_session'], 2).tolist()}",
                        flush=True,
                    )
        finally:
            _stop(sim)
    finally:
        _stop(serve)
    report = {
        "bench": "stream",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "loadavg_at_end": os.getloadavg()},
        "duration_s": duration_s,
        "sessions": list(sessions),
        "headroom_unpaced": headroom,
        "rows": rows,
        "acceptance": acceptance(rows, headroom),
        "wall_s": time.perf_counter() - t_start,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    plot(report, out.with_suffix(".png"))
    report["plot"] = str(out.with_suffix(".png"))
    out.write_text(json.dumps(report, indent=2))
    tmp.cleanup()
    return report


def acceptance(rows: list[dict[str, Any]], headroom: dict[str, float | None]) -> dict[str, Any]:
    """Each check is judged on measured figures only: with none it is "not measured" (never a pass); `verdict` is
    pass only when every check passed."""
    api_headroom = headroom.get("sda_api")
    four = [r for r in rows if r["sessions"] == 4]
    bytes_all = [r["bytes_per_frame"] for r in rows if r["bytes_per_frame"] is not None]
    p95s = [r["command_to_frame_ms"]["p95"] for r in rows if r["command_to_frame_ms"]["p95"] is not None]
    rtfs = [r["rtf_min"] for r in four if r["rtf_min"] is not None]
    fps = [r["fps_min"] for r in four if r["fps_min"] is not None]
    checks = {
        "one_session_headroom_ge_2x_via_api": check(
            None if api_headroom is None else api_headroom >= 2.0, measured=api_headroom, target=">= 2.0x"
        ),
        "four_sessions_each_ge_0_98x_real_time": check(
            min(rtfs) >= 0.98 if rtfs else None,
            measured={r["controller"]: r["rtf_min"] for r in four},
            target=">= 0.98x each",
        ),
        "four_sessions_ge_55_frames_per_s": check(
            min(fps) >= 55 if fps else None,
            measured={r["controller"]: r["fps_min"] for r in four},
            target=">= 55 frames/s each",
        ),
        "frames_le_4_kb": check(
            max(bytes_all) <= 4096 if bytes_all else None, measured=max(bytes_all, default=None), target="<= 4096 B"
        ),
        "command_to_frame_p95_le_50_ms": check(
            max(p95s) <= 50.0 if p95s else None, measured=max(p95s, default=None), target="<= 50 ms"
        ),
    }
    return {**checks, "verdict": verdict(checks.values())}


def plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for c, marker in (("sda_api", "o"), ("sda_onnx", "s")):
        rs = [r for r in report["rows"] if r["controller"] == c]
        n = [r["sessions"] for r in rs]
        axes[0].plot(n, [r["rtf_min"] for r in rs], marker=marker, label=c)
        axes[1].plot(n, [r["fps_min"] for r in rs], marker=marker, label=c)
        axes[2].plot(n, [r["command_to_frame_ms"]["p95"] or 0 for r in rs], marker=marker, label=c)
    for ax, title, target in (
        (axes[0], "min real-time factor per session", 0.98),
        (axes[1], "min frames/s delivered per client", 55),
        (axes[2], "command-to-frame p95 (ms)", 50),
    ):
        ax.axhline(target, color="red", lw=0.8, ls="--")
        ax.set_title(title)
        ax.set_xlabel("concurrent sessions")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
