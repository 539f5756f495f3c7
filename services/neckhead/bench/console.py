"""Console benchmark: `neckhead bench console --out FILE.json` (JSON + PNG beside it).

Against a real `neckhead console` subprocess on a private redis-server (a free port; never the machine's 6379):

1. event latency: a trainer's ProgressLog publishes (trainer/events.py) -> the console -> an SSE client, p50/p95;
2. soak: an hour of 1 Hz training events simulated at 100x (36,000 events in 6 min by default; `--events` scales it
   down, and the report says how far): the console's RSS and CPU before, during and after, every event delivered;
3. the job list on a paper-sized job (301 shard records): GET /v1/jobs against the per-job path it took before
   (GET /v1/jobs/{id}, every record read), medians of `--listing-repeats`;
4. training speed with and without the console attached (its SSE stream followed, the run's file tailed): samples/s
   of the same tiny run (after a discarded warm-up run), `--train-repeats` pairs interleaved AB, BA, ...; the figure
   is the median of the per-pair slowdowns with their spread, and the machine's load is recorded beside it.

Every acceptance check is judged on measured figures only; with none it is "not measured" (never a pass).
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from neckhead.bench.moto_server import stop_process
from neckhead.bench.redis_server import RedisServer
from neckhead.bench.report import check, verdict
from neckhead.bench.server_process import free_port
from neckhead.bench.tiny_model import tiny_dataset

TRAIN = {
    "hidden": (48, 48),
    "pairs_per_epoch": 32768,
    "batch_size": 256,
    "pretrain_epochs_per_layer": 1,
    "finetune_max_epochs": 6,
    "early_stop_patience": 50,
    "finetune_lr": 1e-2,
    "val_pairs": 2000,
    "test_pairs": 2000,
    "threads": 1,
    "time_cap_s": 0.0,
    "device": "cpu",
}


class _Console:
    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        with open(log, "ab") as fh:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "neckhead.cli", "console", "--port", str(self.port)],
                env=env,
                stdout=fh,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with contextlib.suppress(httpx.HTTPError, ValueError):
                if httpx.get(f"{self.url}/v1/health", timeout=1).json()["broker"] == "up":
                    return
            time.sleep(0.1)
        raise RuntimeError(f"the console did not come up; see {log}")

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def cpu_s(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        stop_process(self.proc)


class _Sse:
    """An SSE client in a thread: (receive time, event) of every `train` event."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.got: list[tuple[float, dict[str, Any]]] = []
        self.stopped = threading.Event()
        self.ready = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()
        self.ready.wait(10)

    def _run(self) -> None:
        with (
            contextlib.suppress(httpx.HTTPError),
            httpx.stream("GET", f"{self.url}/v1/events", timeout=httpx.Timeout(5.0, read=60.0)) as response,
        ):
            kind = ""
            for line in response.iter_lines():
                self.ready.set()
                if self.stopped.is_set():
                    return
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("data: ") and kind == "train":
                    self.got.append((time.time(), json.loads(line[6:])))

    def count(self, run: str) -> int:
        return sum(1 for _, e in list(self.got) if e.get("run") == run)


def _pct(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 3) if values else None


def _latency(log_cls: Any, runs_root: Path, url: str, sse: _Sse, n: int) -> dict[str, Any]:
    run_dir = runs_root / "latency"
    run_dir.mkdir(parents=True)
    time.sleep(2.5)  # the console lists run directories every 2 s: let it see this one
    log = log_cls(run_dir, "latency", redis_url=url)
    for i in range(n):
        log.emit("bench", sent_at=time.time(), i=i)
        time.sleep(0.02)
    deadline = time.monotonic() + 10
    while sse.count("latency") < n and time.monotonic() < deadline:
        time.sleep(0.05)
    ms = [1000.0 * (t - e["sent_at"]) for t, e in list(sse.got) if e.get("run") == "latency" and "sent_at" in e]
    return {
        "events": n,
        "received": len(ms),
        "p50_ms": _pct(ms, 50),
        "p95_ms": _pct(ms, 95),
        "p99_ms": _pct(ms, 99),
        "max_ms": round(max(ms), 3) if ms else None,
        "samples_ms": [round(x, 3) for x in ms],
    }


def _soak(
    log_cls: Any, runs_root: Path, url: str, sse: _Sse, console: _Console, events: int, rate_hz: float
) -> dict[str, Any]:
    run_dir = runs_root / "soak"
    run_dir.mkdir(parents=True)
    time.sleep(2.5)
    log = log_cls(run_dir, "soak", redis_url=url)
    rss0, cpu0, t0 = console.rss_mb(), console.cpu_s(), time.monotonic()
    samples: list[tuple[float, float, float]] = [(0.0, rss0, 0.0)]
    next_sample = 2.0
    for i in range(events):
        target = t0 + i / rate_hz
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        log.emit(
            "epoch",
            phase="finetune",
            epoch=i + 1,
            loss=1.0 / (i + 1),
            val_mse=1.0 / (i + 2),
            samples_per_s=10_000,
            eta_s=float(events - i),
        )
        now = time.monotonic() - t0
        if now >= next_sample:
            samples.append((round(now, 2), console.rss_mb(), console.cpu_s() - cpu0))
            next_sample += 2.0
    deadline = time.monotonic() + 15
    while sse.count("soak") < events and time.monotonic() < deadline:
        time.sleep(0.1)
    wall = time.monotonic() - t0
    rss1, cpu1 = console.rss_mb(), console.cpu_s()
    samples.append((round(wall, 2), rss1, cpu1 - cpu0))
    return {
        "events": events,
        "rate_hz": rate_hz,
        "hours_of_a_1_hz_stream": round(events / 3600.0, 3),
        "scaled_down": events < 36_000,
        "received": sse.count("soak"),
        "wall_s": round(wall, 1),
        "rss_start_mb": round(rss0, 1),
        "rss_end_mb": round(rss1, 1),
        "rss_growth_mb": round(rss1 - rss0, 1),
        "cpu_s": round(cpu1 - cpu0, 2),
        "cpu_percent_of_a_core": round(100 * (cpu1 - cpu0) / wall, 2),
        "timeline": [{"t_s": t, "rss_mb": round(r, 1), "cpu_s": round(c, 2)} for t, r, c in samples],
    }


def _train_speed(data: Path, runs_root: Path, tag: str) -> float:
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    cfg = preset_config("sda", "fast", **TRAIN)
    result = train_run(str(data), runs_root / f"speed-{tag}", cfg, progress=False, verify_data=False)
    rates = [h["samples_per_s"] for h in result.card["training"]["history"]]
    return float(np.median(rates))


SETTLE_S = 3.0
"""This long before every measured training run, with the console or without: its start-up (imports, first scans)
is not the steady cost of being attached that the figure is about, and the previous run's writes (checkpoints,
ONNX) settle alike for both (a pause before one kind of run only biased the first version of this bench)."""


def _stop(console: _Console, sse: _Sse) -> None:
    sse.stopped.set()
    console.stop()


def _training_pairs(dataset: Path, runs_root: Path, env: dict[str, str], tmp: Path, pairs: int) -> dict[str, Any]:
    """Training speed with and without the console, as `pairs` interleaved pairs (AB, BA, AB, ...: a drift in the
    machine's load cancels out), each pair's ratio taken on its own: on a shared, loaded machine the load changes
    between pairs far more than within one, so the median of the paired ratios (with its spread) is the figure, not
    a ratio of medians."""
    _train_speed(dataset, runs_root, "warm-up")  # torch's first run in a process is slower: not measured
    rows: list[dict[str, Any]] = []
    console: _Console | None = None
    sse: _Sse | None = None
    try:
        for k in range(pairs):
            rates: dict[bool, float] = {}
            load = os.getloadavg()[0]
            console_cpu_s: float | None = None
            console_share: float | None = None
            for attached in (True, False) if k % 2 == 0 else (False, True):
                if attached and console is None:
                    console = _Console(env, tmp / "console.log")
                    sse = _Sse(console.url)
                elif not attached and console is not None and sse is not None:
                    _stop(console, sse)
                    console = None
                time.sleep(SETTLE_S)  # before every run alike: the previous run's file writes settle too
                cpu0 = console.cpu_s() if console is not None else 0.0
                t0 = time.perf_counter()
                rates[attached] = _train_speed(dataset, runs_root, f"{'with' if attached else 'without'}-{k}")
                if console is not None:
                    used = console.cpu_s() - cpu0
                    console_cpu_s = round(used, 2)
                    console_share = round(100.0 * used / (time.perf_counter() - t0), 2)
            rows.append(
                {
                    "pair": k,
                    "order": "with first" if k % 2 == 0 else "without first",
                    "with": round(rates[True]),
                    "without": round(rates[False]),
                    "slowdown_percent": round(100.0 * (1.0 - rates[True] / rates[False]), 2),
                    "load_1m": round(load, 2),
                    "console_cpu_s_during_the_run_with": console_cpu_s,
                    "console_cpu_percent_of_a_core_during_it": console_share,
                }
            )
    finally:
        if console is not None and sse is not None:
            _stop(console, sse)
    slow = [r["slowdown_percent"] for r in rows]
    return {
        "pairs": rows,
        "slowdown_percent": round(float(np.median(slow)), 2) if slow else None,
        "slowdown_percent_iqr": [_pct(slow, 25), _pct(slow, 75)],
        "slowdown_percent_range": [min(slow), max(slow)] if slow else None,
        "median_with": round(float(np.median([r["with"] for r in rows]))) if rows else None,
        "median_without": round(float(np.median([r["without"] for r in rows]))) if rows else None,
        "method": "median of per-pair slowdowns, pairs interleaved AB/BA",
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in TRAIN.items()},
    }


def _paper_sized_job(template: Path, root: Path) -> Path:
    """A dataset laid out like a paper-grid job (its manifest's grid, 301 shard records like the template's, the
    data files empty: the console never opens them), from a real tiny dataset's records."""
    from neckhead.data.grid import GRIDS

    manifest = json.loads((template / "manifest.json").read_text())
    grid = GRIDS["paper"]
    manifest.update({"grid": grid.to_dict(), "job_id": "paper-sized-bench", "status": "complete"})
    out = root / "paper-sized"
    (out / "shards").mkdir(parents=True)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2))
    record = json.loads(next((template / "shards").glob("*.json")).read_text())
    for plan in grid.shards():
        name = f"shard-{plan.shard_id:06d}"
        rec = {**record, "job_id": "paper-sized-bench", "shard_id": plan.shard_id}
        (out / "shards" / f"{name}.json").write_text(json.dumps(rec, indent=2))
        (out / "shards" / f"{name}.npy").write_bytes(b"")
    return out


def _job_listing(url: str, template: Path, data_root: Path, repeats: int) -> dict[str, Any]:
    """GET /v1/jobs on a paper-sized job (now: the manifest, two listings, the farm's counters) against what it
    cost before this change, which the detail endpoint still does per job (every shard record read)."""
    job = _paper_sized_job(template, data_root)
    times: dict[str, list[float]] = {"list": [], "detail": []}
    with httpx.Client(base_url=url, timeout=30) as client:
        for path in ("/v1/jobs", f"/v1/jobs/{job.name}"):  # warm both (page cache, imports)
            client.get(path).raise_for_status()
        for _ in range(repeats):
            for key, path in (("list", "/v1/jobs"), ("detail", f"/v1/jobs/{job.name}")):
                t0 = time.perf_counter()
                client.get(path).raise_for_status()
                times[key].append(1000.0 * (time.perf_counter() - t0))
        listed = client.get("/v1/jobs").json()["jobs"]
    shards = next((j.get("shards") for j in listed if j.get("id") == job.name), None)
    return {
        "shards": shards,
        "repeats": repeats,
        "list_ms_median": _pct(times["list"], 50),
        "list_ms_iqr": [_pct(times["list"], 25), _pct(times["list"], 75)],
        "before_ms_median": _pct(times["detail"], 50),
        "before_ms_iqr": [_pct(times["detail"], 25), _pct(times["detail"], 75)],
        "before_is": "GET /v1/jobs/{id}: the per-job path GET /v1/jobs took before (every shard record read)",
    }


def run_console_bench(
    out: Path,
    events: int = 36_000,
    rate_hz: float = 100.0,
    latency_events: int = 300,
    train_repeats: int = 6,
    data: Path | None = None,
    listing_repeats: int = 15,
) -> dict[str, Any]:
    from neckhead.trainer.events import ProgressLog

    tmp = Path(tempfile.mkdtemp(prefix="neckhead-bench-console-"))
    redis_server = RedisServer(free_port(), tmp)
    redis_server.start()
    runs_root = tmp / "runs"
    runs_root.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update(
        {
            "NECKHEAD_ENV": "dev",
            "NECKHEAD_BROKER_URL": redis_server.url,
            "NECKHEAD_RUNS_ROOT": str(runs_root),
            "NECKHEAD_DATA_ROOT": str(tmp / "data"),
            "NECKHEAD_REGISTRY_DIR": str(tmp / "registry"),
            "NECKHEAD_STATE_DIR": str(tmp / "state"),
            "NECKHEAD_EMBEDDED_DIR": str(tmp / "emb"),
        }
    )
    report: dict[str, Any] = {
        "bench": "console",
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "load_at_start": [round(x, 2) for x in os.getloadavg()],
    }
    console: _Console | None = None
    old_broker = os.environ.get("NECKHEAD_BROKER_URL")
    try:
        time.sleep(0.3)
        console = _Console(env, tmp / "console.log")
        sse = _Sse(console.url)
        report["latency"] = _latency(ProgressLog, runs_root, redis_server.url, sse, latency_events)
        report["soak"] = _soak(ProgressLog, runs_root, redis_server.url, sse, console, events, rate_hz)
        dataset = data or tiny_dataset(tmp / "tiny")
        report["job_listing"] = _job_listing(console.url, dataset, tmp / "data", listing_repeats)
        os.environ["NECKHEAD_BROKER_URL"] = redis_server.url  # the trainer publishes its events, as on a farm
        if console is not None:
            _stop(console, sse)
            console = None
        report["training"] = _training_pairs(dataset, runs_root, env, tmp, train_repeats)
    finally:
        if old_broker is None:
            os.environ.pop("NECKHEAD_BROKER_URL", None)
        else:
            os.environ["NECKHEAD_BROKER_URL"] = old_broker
        if console is not None:
            console.stop()
        redis_server.stop()
    report["load_at_end"] = [round(x, 2) for x in os.getloadavg()]
    report["acceptance"] = acceptance(report)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    plot(report, out.with_suffix(".png"))
    report["plot"] = str(out.with_suffix(".png"))
    out.write_text(json.dumps(report, indent=2))
    shutil.rmtree(tmp, ignore_errors=True)
    return report


def acceptance(report: dict[str, Any]) -> dict[str, Any]:
    lat = report.get("latency") or {}
    soak = report.get("soak") or {}
    train = report.get("training") or {}
    p95 = lat.get("p95_ms")
    growth, cpu = soak.get("rss_growth_mb"), soak.get("cpu_percent_of_a_core")
    delivered = soak.get("received") == soak.get("events") if soak else None
    slowdown = train.get("slowdown_percent")
    checks = {
        "event_latency_p95_le_100_ms": check(None if p95 is None else p95 <= 100.0, measured=p95, target="<= 100 ms"),
        "soak_every_event_delivered": check(delivered, measured=soak.get("received"), target=soak.get("events")),
        "soak_rss_growth_le_50_mb": check(
            None if growth is None else growth <= 50.0,
            measured=growth,
            target="<= 50 MB",
            scaled_down=soak.get("scaled_down"),
        ),
        "soak_cpu_le_25_percent_of_a_core": check(
            None if cpu is None else cpu <= 25.0, measured=cpu, target="<= 25 % at 100 events/s"
        ),
        "training_slowdown_le_2_percent": check(
            None if slowdown is None else slowdown <= 2.0, measured=slowdown, target="<= 2 %"
        ),
    }
    return {**checks, "verdict": verdict(checks.values())}


def plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    samples = (report.get("latency") or {}).get("samples_ms") or []
    if samples:
        axes[0].hist(samples, bins=40)
    axes[0].set_title("publish -> SSE client latency (ms)")
    timeline = (report.get("soak") or {}).get("timeline") or []
    if timeline:
        axes[1].plot([p["t_s"] for p in timeline], [p["rss_mb"] for p in timeline], label="RSS (MB)")
        twin = axes[1].twinx()
        twin.plot([p["t_s"] for p in timeline], [p["cpu_s"] for p in timeline], color="tab:orange", label="CPU (s)")
        twin.set_ylabel("console CPU seconds")
    soak = report.get("soak") or {}
    axes[1].set_title(f"console during {soak.get('events', 0):,} events at {soak.get('rate_hz', 0):g}/s")
    axes[1].set_xlabel("s")
    axes[1].set_ylabel("RSS (MB)")
    train = report.get("training") or {}
    pairs = train.get("pairs") or []
    if pairs:
        axes[2].plot([r["pair"] for r in pairs], [r["slowdown_percent"] for r in pairs], "o", label="pair")
        axes[2].axhline(train["slowdown_percent"], color="tab:red", label="median")
        axes[2].axhline(2.0, color="grey", linestyle="--", label="target 2 %")
        axes[2].set_xlabel("pair (AB, BA, ...)")
        axes[2].legend()
    axes[2].set_title(f"training slowdown with the console (median {train.get('slowdown_percent')} %)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
