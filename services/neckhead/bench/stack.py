"""`neckhead bench stack`: the whole stack (`neckhead up` on a private Redis) under load and faults at once.

Load, together: a datagen job on the farm (the CLI's coordinator, the stack's worker), a training run submitted to
the train queue, live simulation sessions through the inference API (WebSocket clients through nginx, counting
frames), and an open-loop stream of `/v1/activations` through the one origin. Faults, in turn: SIGKILL of the datagen
worker (mid-shard), a restart of Redis (AOF on: the compose settings), SIGKILL of one of the inference API's
replicas (`up` runs 2 behind nginx, which retries a failed request on the other, and restarts crashed services with
backoff). Then: the job's shards against a serial run's (sha256), the run's model.onnx against an unbroken run's,
the sessions' frame rate and real-time factor through the faults, the API's latency and errors per second, `up`'s
restarts, and a clean stop (exit code, no process left). A check without its figures is "not measured", never a
pass.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.redis_server import RedisServer
from neckhead.stack.supervisor import free_port

TRAIN_FLAGS = [
    "--arch",
    "sda",
    "--preset",
    "fast",
    "--pairs-per-epoch",
    "8192",
    "--batch-size",
    "256",
    "--pretrain-epochs-per-layer",
    "1",
    "--finetune-max-epochs",
    "6",
    "--threads",
    "1",
    "--seed",
    "0",
    "--device",
    "cpu",
]


@dataclass(frozen=True)
class StackBenchConfig:
    rate: float = 500.0
    sessions: int = 4
    phase_s: float = 10.0
    """Steady load before the faults (and the least time after the last one)."""
    grid: str = "head=-50:50:5,shoulders=-25:25:5,shard=9"
    plot: Path | None = None
    fault_gap_s: float = 6.0
    deadline_s: float = 420.0


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", "PYTHONUNBUFFERED": "1", **extra})
    return env


def _neckhead(*args: str) -> list[str]:
    return [sys.executable, "-m", "neckhead.cli", *args]


# --- the private Redis -------------------------------------------------------------------------------------------


# --- references (before the stack starts) ------------------------------------------------------------------------


def _tiny_registry(base: Path) -> tuple[Path, Path]:
    """A small SdA on the tiny grid, registered (the model the sessions and the load use); (registry, dataset)."""
    from neckhead.bench.tiny_model import tiny_registry

    models = tiny_registry(base, {"sda-tiny": "sda"}, data=base / "tiny-data")
    return Path(models.registry), models.data


def _serial_shards(grid: str, out: Path) -> tuple[dict[str, str], float]:
    from neckhead.biomech.model import builtin_model
    from neckhead.biomech.statics import StaticsSettings
    from neckhead.data.grid import parse_grid
    from neckhead.data.storage import Storage
    from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run

    model = builtin_model()
    storage = Storage(str(out))
    manifest, _ = prepare_output(
        storage, JobSpec(parse_grid(grid), ModelRef.of(model, None, None, None), StaticsSettings()), model
    )
    t = time.perf_counter()
    serial_run(storage, manifest, model)
    return _dataset_shas(out), time.perf_counter() - t


def _dataset_shas(root: Path) -> dict[str, str]:
    out = {"manifest.json": _sha(root / "manifest.json")} if (root / "manifest.json").is_file() else {}
    shards = root / "shards"
    if shards.is_dir():
        out.update({f"shards/{p.name}": _sha(p) for p in sorted(shards.iterdir()) if p.suffix == ".npy"})
    return out


# --- the load: an open loop of /v1/activations through nginx (its own process) -----------------------------------


def _response_head(head: bytes) -> tuple[int, int, bool]:
    """Status, Content-Length and whether the server closes the connection after this response. nginx ends a
    keep-alive connection after `keepalive_requests` (1,000) answers with `Connection: close`: reusing it failed
    the next request of all 8 connections every 16 s at 500 req/s (a bug of this client, fixed)."""
    length, closing = 0, False
    for line in head.split(b"\r\n"):
        lower = line.lower()
        if lower.startswith(b"content-length:"):
            length = int(line.split(b":", 1)[1])
        closing = closing or lower.replace(b" ", b"") == b"connection:close"
    return int(head[9:12]), length, closing


def _loadgen(port: int, request: bytes, rate: float, stop: Any, conn: Any, connections: int = 8) -> None:
    import asyncio

    async def main() -> list[tuple[float, float, int]]:
        results: list[tuple[float, float, int]] = []
        pool: asyncio.Queue[tuple[asyncio.StreamReader, asyncio.StreamWriter] | None] = asyncio.Queue()
        for _ in range(connections):
            pool.put_nowait(None)

        async def one(intended: float) -> None:
            pair = await pool.get()
            try:
                if pair is None:
                    pair = await asyncio.wait_for(asyncio.open_connection("127.0.0.1", port), 2.0)
                reader, writer = pair
                writer.write(request)
                head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 5.0)
                status, length, closing = _response_head(head)
                await asyncio.wait_for(reader.readexactly(length), 5.0)
                results.append((intended - t0, time.perf_counter() - intended, status))
                if closing:
                    writer.close()
                    pair = None
                pool.put_nowait(pair)
            except (TimeoutError, OSError, asyncio.IncompleteReadError, ValueError):
                results.append((intended - t0, math.nan, 0))
                if pair is not None:
                    pair[1].close()
                pool.put_nowait(None)

        tasks: set[asyncio.Task[None]] = set()
        t0 = time.perf_counter()
        i = 0
        while not stop.is_set():
            intended = t0 + i / rate
            while (delay := intended - time.perf_counter()) > 0:
                await asyncio.sleep(delay if delay > 0.0015 else 0)
            task = asyncio.create_task(one(intended))
            tasks.add(task)
            task.add_done_callback(tasks.discard)
            i += 1
        if tasks:
            await asyncio.wait(tasks, timeout=10)
        return results

    conn.send(asyncio.run(main()))
    conn.close()


# --- the sessions ------------------------------------------------------------------------------------------------


class _Session(threading.Thread):
    """A viewer without a browser: creates a session through nginx and reads its stream until stopped (reconnecting
    to the same session if the socket drops); records (wall, sim time, real-time factor, fallback) per frame."""

    def __init__(self, base: str, t0: float, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.base, self.t0, self.stop = base, t0, stop
        self.frames: list[tuple[float, float, float, bool]] = []
        self.reconnects = 0
        self.error = ""
        self.sid = ""

    def run(self) -> None:
        import httpx
        from websockets.sync.client import connect

        from neckhead.simulation.wire import sim_pb2 as pb

        try:
            r = httpx.post(f"{self.base}/api/sim/v1/sessions", json={"controller": "sda"}, timeout=20)
            r.raise_for_status()
            self.sid = r.json()["id"]
        except Exception as exc:  # reported, not raised: the bench goes on
            self.error = f"create: {exc}"
            return
        url = self.base.replace("http://", "ws://") + f"/api/sim/v1/sessions/{self.sid}/stream"
        while not self.stop.is_set():
            try:
                with connect(url, max_size=None, open_timeout=10) as ws:
                    while not self.stop.is_set():
                        raw = ws.recv(timeout=5)
                        msg = pb.ServerMessage.FromString(raw if isinstance(raw, bytes) else raw.encode())
                        if msg.WhichOneof("kind") == "frame":
                            f = msg.frame
                            self.frames.append(
                                (
                                    time.perf_counter() - self.t0,
                                    f.sim_time_s,
                                    f.realtime_factor,
                                    bool(f.controller.fallback),
                                )
                            )
            except Exception as exc:
                if self.stop.is_set():
                    break
                self.reconnects += 1
                self.error = f"stream: {exc}"
                time.sleep(0.5)
        import contextlib

        with contextlib.suppress(Exception):
            httpx.delete(f"{self.base}/api/sim/v1/sessions/{self.sid}", timeout=5)


# --- the bench ---------------------------------------------------------------------------------------------------


def descendants(pid: int) -> set[int]:
    """Every process below `pid` (from /proc/PID/task/*/children), recursively: what `up` must leave behind none of."""
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(c) for c in (task / "children").read_text().split()]
            except (OSError, ValueError):
                continue
            for kid in kids:
                if kid not in out:
                    out.add(kid)
                    todo.append(kid)
    return out


def alive(pid: int) -> bool:
    """True for a process that exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _state(work: Path) -> dict[str, Any]:
    try:
        state: dict[str, Any] = json.loads((work / "state" / "state.json").read_text())
        return state
    except (OSError, ValueError):
        return {}


def _wait_line(log: Path, text: str, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"neckhead up exited with {proc.returncode}:\n{log.read_text(errors='replace')[-3000:]}")
        if text in log.read_text(errors="replace"):
            return
        time.sleep(0.3)
    raise RuntimeError(f"neckhead up not ready in {timeout_s:g} s:\n{log.read_text(errors='replace')[-3000:]}")


def _bins(t: np.ndarray, width: float = 1.0) -> np.ndarray:
    return np.floor(t / width).astype(int)


def _api_figures(results: list[tuple[float, float, int]], windows: dict[str, tuple[float, float]]) -> dict[str, Any]:
    if not results:
        return {}
    arr = np.asarray(results, dtype=np.float64)
    t, lat, status = arr[:, 0], arr[:, 1] * 1e3, arr[:, 2].astype(int)
    ok = status == 200

    def stats(mask: np.ndarray) -> dict[str, Any]:
        good = lat[mask & ok]
        out: dict[str, Any] = {"requests": int(mask.sum()), "errors": int((mask & ~ok).sum())}
        if good.size:
            out.update(
                {"p50_ms": round(float(np.percentile(good, 50)), 2), "p99_ms": round(float(np.percentile(good, 99)), 2)}
            )
        span = float(t[mask].max() - t[mask].min()) if mask.sum() > 1 else 0.0
        out["achieved_rps"] = round(float((mask & ok).sum()) / span, 1) if span > 0 else None
        return out

    out: dict[str, Any] = {"all": stats(np.ones_like(ok))}
    for name, (a, b) in windows.items():
        out[name] = stats((t >= a) & (t < b))
    codes: dict[str, int] = {}
    for s in status[~ok]:
        codes[str(s) if s else "connection"] = codes.get(str(s) if s else "connection", 0) + 1
    out["error_codes"] = codes
    per_s = []
    for b in np.unique(_bins(t)):
        m = _bins(t) == b
        good = lat[m & ok]
        per_s.append(
            {
                "t": int(b),
                "p50_ms": float(np.percentile(good, 50)) if good.size else None,
                "p99_ms": float(np.percentile(good, 99)) if good.size else None,
                "errors": int((m & ~ok).sum()),
                "requests": int(m.sum()),
            }
        )
    out["per_s"] = per_s
    return out


def _session_figures(sessions: list[_Session], windows: dict[str, tuple[float, float]]) -> dict[str, Any]:
    out: dict[str, Any] = {"sessions": []}
    for s in sessions:
        f = np.asarray(s.frames, dtype=np.float64) if s.frames else np.zeros((0, 4))
        rec: dict[str, Any] = {"id": s.sid, "frames": len(s.frames), "reconnects": s.reconnects, "error": s.error}
        for name, (a, b) in windows.items():
            m = (f[:, 0] >= a) & (f[:, 0] < b)
            span = b - a
            if m.sum() > 1:
                sim_span = float(f[m, 1].max() - f[m, 1].min())
                wall_span = float(f[m, 0].max() - f[m, 0].min())
                rec[name] = {
                    "fps": round(float(m.sum()) / span, 1),
                    "realtime_factor": round(sim_span / wall_span, 3) if wall_span > 0 else None,
                    "reported_rtf_median": round(float(np.median(f[m, 2])), 3),
                    "fallback_frames": int(f[m, 3].sum()),
                }
            else:
                rec[name] = {"fps": 0.0, "realtime_factor": None, "fallback_frames": 0}
        per_s = []
        if len(f):
            for b in np.unique(_bins(f[:, 0])):
                m = _bins(f[:, 0]) == b
                per_s.append(
                    {
                        "t": int(b),
                        "frames": int(m.sum()),
                        "rtf": float(np.median(f[m, 2])),
                        "fallback": int(f[m, 3].sum()),
                    }
                )
        rec["per_s"] = per_s
        out["sessions"].append(rec)
    for name in windows:
        vals = [r[name]["fps"] for r in out["sessions"]]
        rtfs = [r[name]["realtime_factor"] for r in out["sessions"] if r[name]["realtime_factor"] is not None]
        out[name] = {
            "fps_min": min(vals) if vals else None,
            "fps_median": float(np.median(vals)) if vals else None,
            "rtf_min": min(rtfs) if rtfs else None,
            "rtf_median": float(np.median(rtfs)) if rtfs else None,
        }
    return out


def _check(measured: Any, ok: bool | None, target: str) -> dict[str, Any]:
    if ok is None or measured is None:
        return {"status": "not measured", "target": target}
    return {"status": "pass" if ok else "fail", "measured": measured, "target": target}


def run_stack_bench(cfg: StackBenchConfig, work_dir: Path) -> dict[str, Any]:  # noqa: C901, PLR0912, PLR0915
    import httpx

    if work_dir.exists():
        shutil.rmtree(work_dir)
    work_dir.mkdir(parents=True)
    result: dict[str, Any] = {
        "config": {
            "rate": cfg.rate,
            "sessions": cfg.sessions,
            "phase_s": cfg.phase_s,
            "grid": cfg.grid,
            "cpus": os.cpu_count(),
        },
        # The machine's 1/5/15-minute load averages: before the bench, when the load starts, at the end.
        "load_avg": {"start": list(os.getloadavg())},
    }
    t_setup = time.perf_counter()
    print(
        "bench stack: a tiny model for the sessions and the load, then the references (serial shards, an "
        "unbroken training run) ...",
        flush=True,
    )
    registry, tiny = _tiny_registry(work_dir)
    serial, serial_s = _serial_shards(cfg.grid, work_dir / "serial")
    ref_run = work_dir / "reference-run"
    subprocess.run(
        _neckhead("train", "--data", str(tiny), "--out", str(ref_run), *TRAIN_FLAGS, "--quiet"),
        env=_env(),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    result["references"] = {
        "serial_shards": len(serial) - 1,
        "serial_s": round(serial_s, 2),
        "unbroken_model_sha256": _sha(ref_run / "model.onnx"),
    }
    print(
        f"  serial: {len(serial) - 1} shards in {serial_s:.1f} s; unbroken run {ref_run} "
        f"({time.perf_counter() - t_setup:.0f} s so far)",
        flush=True,
    )

    rds = RedisServer(free_port(), work_dir / "redis", aof=True)
    rds.start()
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    up_log = work_dir / "up.log"
    env = _env(
        NECKHEAD_BROKER_URL=rds.url,
        NECKHEAD_STALL_TIMEOUT_S="5",
        NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S="10",
        NECKHEAD_UNACKED_RESTORE_INTERVAL_S="2",
        NECKHEAD_VISIBILITY_TIMEOUT_S="600",
        NECKHEAD_TASK_TIME_LIMIT_S="120",
        NECKHEAD_TASK_SOFT_TIME_LIMIT_S="100",
    )
    with up_log.open("wb") as fh:
        up = subprocess.Popen(
            _neckhead(
                "up",
                "--port",
                str(port),
                "--registry",
                str(registry),
                "--data-root",
                str(work_dir / "data"),
                "--runs-root",
                str(work_dir / "runs"),
                "--state-dir",
                str(work_dir / "state"),
            ),
            env=env,
            stdout=fh,
            stderr=subprocess.STDOUT,
        )
    faults: list[dict[str, Any]] = []
    stop_sessions = threading.Event()
    ctx = multiprocessing.get_context("spawn")
    stop_load = ctx.Event()
    sessions: list[_Session] = []
    load_results: list[tuple[float, float, int]] = []
    tree: set[int] = set()
    try:
        t = time.monotonic()
        _wait_line(up_log, "(Ctrl-C stops)", up, 180.0)
        result["up_ready_s"] = round(time.monotonic() - t, 1)
        tree = descendants(up.pid)
        info = httpx.get(f"{base}/api/inference/v1/models", timeout=10).json()["models"][0]
        from neckhead.bench.api.payloads import v1_body

        body = json.dumps(v1_body(info["v1_fields"], 1, np.random.default_rng(0), False)).encode()
        request = (
            f"POST /api/inference/v1/activations HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
            f"application/json\r\nContent-Length: {len(body)}\r\n\r\n"
        ).encode() + body
        parent, child = ctx.Pipe(duplex=False)
        loadgen = ctx.Process(target=_loadgen, args=(port, request, cfg.rate, stop_load, child), daemon=True)
        t0 = time.perf_counter()
        result["load_avg"]["load_started"] = list(os.getloadavg())
        loadgen.start()
        sessions = [_Session(base, t0, stop_sessions) for _ in range(cfg.sessions)]
        for s in sessions:
            s.start()
        run_id = "bench-run"
        run_dir = work_dir / "runs" / run_id
        subprocess.run(
            _neckhead("train", "--data", str(tiny), "--out", str(run_dir), *TRAIN_FLAGS, "--submit", "--detach"),
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        print(
            f"stack ready in {result['up_ready_s']} s at {base}/: {cfg.rate:g} req/s, {cfg.sessions} sessions, a "
            f"training run; the datagen job and the faults after {cfg.phase_s:g} s",
            flush=True,
        )

        def now() -> float:
            return time.perf_counter() - t0

        time.sleep(cfg.phase_s)
        job_out = work_dir / "data" / "bench-job"
        job = subprocess.Popen(
            _neckhead("datagen", "--grid", cfg.grid, "--out", str(job_out), "--workers", "0", "--quiet", "--json"),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        job_started = now()
        # Fault 1: SIGKILL the datagen worker once a shard is in flight (its pool child computing it).
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not list((job_out / "shards").glob("*.json")):
            time.sleep(0.1)
        worker = _state(work_dir).get("services", {}).get("datagen", {}).get("pid")
        if worker:
            os.kill(int(worker), signal.SIGKILL)
            faults.append({"t": round(now(), 2), "fault": "SIGKILL datagen worker", "pid": worker})
            print(f"  t={now():5.1f} s: SIGKILL the datagen worker (pid {worker})", flush=True)
        time.sleep(cfg.fault_gap_s)
        faults.append({"t": round(now(), 2), "fault": "restart Redis"})
        print(f"  t={now():5.1f} s: restart Redis", flush=True)
        rds.stop(graceful=True)
        time.sleep(1.0)
        rds.start()
        faults[-1]["down_s"] = round(now() - faults[-1]["t"], 2)
        time.sleep(cfg.fault_gap_s)
        api = _state(work_dir).get("services", {}).get("inference-1", {}).get("pid")
        if api:
            os.kill(int(api), signal.SIGKILL)
            faults.append({"t": round(now(), 2), "fault": "SIGKILL inference replica 1", "pid": api})
            print(f"  t={now():5.1f} s: SIGKILL inference replica 1 of the API (pid {api})", flush=True)
        last_fault = now()
        # Until the job and the run are done (and a steady tail after the last fault).
        job_report: dict[str, Any] = {}
        run_record: dict[str, Any] = {}
        hard = time.monotonic() + cfg.deadline_s
        while time.monotonic() < hard:
            if job.poll() is not None and not job_report:
                out, err = job.communicate()
                try:
                    job_report = json.loads(out or b"{}")
                except ValueError:
                    job_report = {"error": err.decode(errors="replace")[-2000:]}
                job_report["exit_code"] = job.returncode
                job_report["finished_t"] = round(now(), 2)
            try:
                r = httpx.get(f"{base}/api/console/v1/runs/{run_id}", timeout=5)
                if r.status_code == 200:
                    run_record = r.json()
            except httpx.HTTPError:
                pass
            run_final = run_record.get("status") in ("done", "failed", "cancelled")
            if job_report and run_final and now() - last_fault >= cfg.phase_s:
                break
            time.sleep(1.0)
        end = now()
        result["load_avg"]["end"] = list(os.getloadavg())
    finally:
        stop_load.set()
        stop_sessions.set()
        for s in sessions:
            s.join(15)
        try:
            if parent.poll(30):
                load_results = parent.recv()
        except (NameError, EOFError, OSError):
            pass
        tree |= descendants(up.pid)
        t_stop = time.monotonic()
        if up.poll() is None:
            up.send_signal(signal.SIGTERM)
        try:
            up_code = up.wait(180)
        except subprocess.TimeoutExpired:
            up.kill()
            up_code = -9
        stop_s = time.monotonic() - t_stop
        rds.stop(graceful=True)
    left = sorted(p for p in tree if alive(p))
    state = _state(work_dir)
    windows = {
        "before": (1.0, faults[0]["t"] if faults else end),
        "faults": (faults[0]["t"] if faults else end, last_fault + 5.0),
        "after": (last_fault + 5.0, end),
    }
    job_shas = _dataset_shas(work_dir / "data" / "bench-job")
    identical = job_shas == serial
    model = run_dir / "model.onnx"
    same_weights = model.is_file() and _sha(model) == result["references"]["unbroken_model_sha256"]
    api = _api_figures(load_results, windows)
    sess = _session_figures(sessions, windows)
    restarts = [
        e
        for e in state.get("events", [])
        if e["kind"] in ("exited", "restarted", "ready")
        and e.get("t", 0) > 0
        and (e["service"] == "datagen" or e["service"].startswith("inference"))
    ]
    result.update(
        {
            "faults": faults,
            "windows_s": {k: [round(a, 2), round(b, 2)] for k, (a, b) in windows.items()},
            "datagen": {
                "job": {
                    k: job_report.get(k)
                    for k in (
                        "status",
                        "shards_committed",
                        "shards_total",
                        "poses",
                        "wall_s",
                        "exit_code",
                        "finished_t",
                        "dead_letters",
                        "error",
                    )
                },
                "started_t": round(job_started, 2),
                "shards": len(job_shas) - (1 if job_shas else 0),
                "byte_identical_to_serial": identical,
                "differing": sorted(k for k in set(serial) | set(job_shas) if serial.get(k) != job_shas.get(k)),
            },
            "training": {
                "status": run_record.get("status"),
                "attempts": run_record.get("attempts"),
                "error": run_record.get("error"),
                "same_weights_as_unbroken": same_weights,
                "model_sha256": _sha(model) if model.is_file() else None,
            },
            "sessions": sess,
            "api": api,
            "supervisor": {
                "inference_replicas": sum(1 for k in state.get("services", {}) if k.split("-")[-1].isdigit()),
                "restarts": {k: v.get("restarts") for k, v in state.get("services", {}).items()},
                "events": restarts,
            },
            "stop": {
                "exit_code": up_code,
                "stop_s": round(stop_s, 1),
                "processes_seen": len(tree),
                "left_behind": left,
            },
            "wall_s": round(time.perf_counter() - t_setup, 1),
        }
    )
    lost = {
        "datagen_shards_missing_or_different": len(result["datagen"]["differing"]),
        "training_run_lost": run_record.get("status") != "done",
        "sessions_lost": sum(1 for s in sessions if not s.frames or s.frames[-1][0] < end - 5.0),
        "api_requests_failed": api.get("all", {}).get("errors"),
    }
    result["lost"] = lost
    faults_rtf = sess.get("faults", {}).get("rtf_min")
    result["acceptance"] = {
        "datagen_byte_identical": _check(
            f"{result['datagen']['shards']} shards",
            identical if job_shas else None,
            "every shard's sha256 as the serial run's",
        ),
        "training_same_weights": _check(
            run_record.get("status"),
            same_weights if model.is_file() else None,
            "model.onnx identical to an unbroken run's",
        ),
        "sessions_through_faults": _check(
            faults_rtf, None if faults_rtf is None else lost["sessions_lost"] == 0, "every session streaming to the end"
        ),
        "sessions_realtime": _check(
            sess.get("before", {}).get("rtf_min"),
            None if sess.get("before", {}).get("rtf_min") is None else sess["before"]["rtf_min"] >= 0.9,
            "real-time factor >= 0.9 before faults",
        ),
        "api_nothing_lost": _check(
            api.get("all", {}).get("errors"), None if not api else api["all"]["errors"] == 0, "0 failed requests"
        ),
        "api_p99_before_faults": _check(
            api.get("before", {}).get("p99_ms"),
            None if api.get("before", {}).get("p99_ms") is None else api["before"]["p99_ms"] <= 50.0,
            "p99 <= 50 ms at the offered rate",
        ),
        "clean_stop": _check(up_code, up_code == 0 and not left, "exit 0, no process left"),
    }
    if cfg.plot is not None:
        _plot(result, cfg.plot)
    return result


def _plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    per_s = result["api"].get("per_s", [])
    ts = [p["t"] for p in per_s]
    a1.plot(ts, [p["p50_ms"] if p["p50_ms"] is not None else np.nan for p in per_s], label="p50")
    a1.plot(ts, [p["p99_ms"] if p["p99_ms"] is not None else np.nan for p in per_s], label="p99")
    a1.set_yscale("log")
    a1.set_ylabel("/v1/activations ms")
    ax = a1.twinx()
    ax.bar(ts, [p["errors"] for p in per_s], color="red", alpha=0.3, label="errors/s")
    ax.set_ylabel("errors / s")
    a1.legend(loc="upper left")
    for s in result["sessions"]["sessions"]:
        a2.plot([p["t"] for p in s["per_s"]], [p["frames"] for p in s["per_s"]], lw=1)
        a3.plot([p["t"] for p in s["per_s"]], [p["rtf"] for p in s["per_s"]], lw=1)
    a2.set_ylabel("frames / s per session")
    a3.set_ylabel("real-time factor")
    a3.set_xlabel("s since the load started")
    for a in (a1, a2, a3):
        for f in result["faults"]:
            a.axvline(f["t"], color="k", ls="--", lw=0.8)
    for f in result["faults"]:
        a1.annotate(f["fault"], (f["t"], 1), rotation=90, fontsize=7, xycoords=("data", "axes fraction"), va="top")
    fig.suptitle(
        f"bench stack: {result['config']['rate']:g} req/s + {result['config']['sessions']} sessions + a farm "
        "job + a training run, with faults"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
