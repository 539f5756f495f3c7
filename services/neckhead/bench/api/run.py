"""`run_api_bench`: start the servers, verify, run the declared phases `repeat` times, and report."""

from __future__ import annotations

import os
import platform
import sys
import time
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.api.config import TARGETS, ApiBenchConfig, ApiBenchError
from neckhead.bench.api.loadgen import run_loadgen
from neckhead.bench.api.payloads import build_requests
from neckhead.bench.api.phases import PhaseSpec, server_phases, sleeping_generator_phases, two_thread_phases
from neckhead.bench.api.report import figures, judge, plot_api
from neckhead.bench.api.verify import raw_ort, verify
from neckhead.bench.server_process import ServerProcess, ServerStartError
from neckhead.modelcard.registry import ModelVersion, Registry

Runs = dict[str, dict[str, Any]]


def _machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions: dict[str, str | None] = {}
    for pkg in ("onnxruntime", "fastapi", "starlette", "uvicorn", "uvloop", "httptools", "orjson", "numpy"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "loadavg_before": list(os.getloadavg()),
        "packages": versions,
    }


def _busy_jiffies() -> tuple[float, float, float]:
    """(all CPUs' busy seconds from /proc/stat, this process' and its reaped children's CPU seconds, seconds the
    hypervisor stole from this VM)."""
    try:
        fields = [float(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return 0.0, 0.0, 0.0
    tick = os.sysconf("SC_CLK_TCK")
    busy = (sum(fields[:7]) - fields[3] - fields[4]) / tick  # user nice system irq softirq (not idle, iowait, steal)
    t = os.times()
    return busy, t.user + t.system + t.children_user + t.children_system, fields[7] / tick


def _by_name(results: list[dict[str, Any]]) -> Runs:
    return {r["summary"]["name"]: r for r in results}


def _run(
    server: ServerProcess,
    specs: list[PhaseSpec],
    reqs: Any,
    cfg: ApiBenchConfig,
    cpu: int | None,
    timeout_s: float,
    busy_poll: bool,
    first: bool,
) -> Runs:
    """One pass over `specs` (warm-ups only on the first pass)."""
    phases = [s.to_loadgen(reqs, cfg) for s in specs if first or not s.warmup]
    runs = _by_name(run_loadgen(server.port, phases, cpu, timeout_s, busy_poll=busy_poll))
    runs.pop("warmup", None)
    return runs


def _start(cfg: ApiBenchConfig, env: dict[str, str], cpu: int | None) -> ServerProcess:
    server = ServerProcess(cfg.model, cfg.registry, env, cpu, cfg.server_log)
    try:
        server.wait_ready()
    except ServerStartError as exc:
        server.stop()
        raise ApiBenchError(str(exc)) from exc
    return server


def _info(server: ServerProcess, name: str) -> dict[str, Any]:
    import httpx

    info: dict[str, Any] = next(
        m for m in httpx.get(f"{server.url}/v1/models", timeout=5).json()["models"] if m["name"] == name
    )
    return info


def run_api_bench(cfg: ApiBenchConfig) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Run every phase `cfg.repeat` times; (result JSON, latency arrays of the first run for the plot)."""
    registry = Registry(cfg.registry) if cfg.registry is not None else Registry(Path("out/registry"))
    mv = registry.resolve(cfg.model, promoted=True)
    machine = _machine()
    server_cpu, gen_cpu = (0, 1) if cfg.pin and (os.cpu_count() or 1) >= 2 else (None, None)
    env = {
        "NECKHEAD_ACCESS_LOG": "true" if cfg.access_log else "false",
        "NECKHEAD_ORT_INTRA_OP_THREADS": "1",
        **cfg.extra_env,
    }
    timeout = 120.0 + 40 * cfg.duration_s
    big = cfg.big_batch
    result = _result_header(cfg, mv, machine)
    print(
        f"bench api: {mv.name}@v{mv.version} ({mv.card['arch']}), server on cpu {server_cpu}, load generator on "
        f"cpu {gen_cpu}, {cfg.repeat} run(s)",
        file=sys.stderr,
    )
    busy0, own0, steal0 = _busy_jiffies()
    wall0 = time.monotonic()
    runs = _one_thread_runs(cfg, mv, env, server_cpu, gen_cpu, timeout, result)
    two = _two_thread_runs(cfg, mv, env, timeout, result) if cfg.two_thread_server else []

    print("  raw ONNX Runtime in process ...", file=sys.stderr)
    raw1 = raw_ort(mv, 1, False, big, cfg.duration_s, server_cpu)
    raw2 = raw_ort(mv, 2, True, big, cfg.duration_s, None)
    result["raw_ort"] = {"threads_1": raw1, "threads_2": raw2}

    per_run = [figures(r, two[k] if two else {}, cfg) for k, r in enumerate(runs)]
    result.update(per_run[0]["detail"])  # every phase's figures, from the first run
    result["detail_from_run"] = 1
    result["machine"]["loadavg_after"] = list(os.getloadavg())
    _judge_quiet(result["machine"], (busy0, own0, steal0), wall0)
    judge(result, per_run, raw1, raw2, cfg)
    arrays = {
        "open_rate": runs[0][f"open_{cfg.rate:g}_v1_json"]["latencies_ms"],
        "sustained": runs[0][f"open_{cfg.sustained_rate:g}_v1_json"]["latencies_ms"],
    }
    if cfg.plot is not None:
        plot_api(result, arrays, cfg.plot)
        result["plot"] = str(cfg.plot)
    return result, arrays


def _result_header(cfg: ApiBenchConfig, mv: ModelVersion, machine: dict[str, Any]) -> dict[str, Any]:
    """The result's model, machine, config, targets and phase plan (before anything runs)."""
    return {
        "model": {
            "ref": cfg.model,
            "name": mv.name,
            "version": mv.version,
            "arch": mv.card["arch"],
            "sha256": mv.card["onnx"]["sha256"],
            "n_in": mv.card["inputs"][0]["shape"][-1],
        },
        "machine": machine,
        "config": {**asdict(cfg), "registry": str(cfg.registry)},
        "targets": TARGETS,
        "phases": {
            "server": [asdict(s) for s in server_phases(cfg)],
            "sleeping_generator": [asdict(s) for s in sleeping_generator_phases(cfg)],
            "two_thread_server": [asdict(s) for s in two_thread_phases(cfg)] if cfg.two_thread_server else [],
        },
    }


def _one_thread_runs(
    cfg: ApiBenchConfig,
    mv: ModelVersion,
    env: dict[str, str],
    server_cpu: int | None,
    gen_cpu: int | None,
    timeout: float,
    result: dict[str, Any],
) -> list[Runs]:
    """The pinned one-thread server: its settings and checks into `result`, then `cfg.repeat` passes of the server
    phases and the sleeping-generator phases."""
    runs: list[Runs] = [{} for _ in range(cfg.repeat)]
    server = _start(cfg, env, server_cpu)
    try:
        info = _info(server, mv.name)
        result["server_settings"] = {
            "ort_intra_op_threads": 1,
            "ort_allow_spinning": False,
            "inline_max_batch": 64,
            "access_log": cfg.access_log,
            "workers": 1,
            "loop": "uvloop",
            "http": "httptools",
            "cpu": server_cpu,
            "generator_cpu": gen_cpu,
            "generator": "busy-polling" if cfg.busy_poll else "sleeping",
        }
        result["verify"] = verify(server, mv, info)
        reqs = build_requests(info, server.port, cfg.big_batch, np.random.default_rng(0))
        for k in range(cfg.repeat):
            print(
                f"  run {k + 1}/{cfg.repeat}: {len(server_phases(cfg))} phases of ~{cfg.duration_s:g} s against "
                f"{server.url} ...",
                file=sys.stderr,
            )
            runs[k].update(_run(server, server_phases(cfg), reqs, cfg, gen_cpu, timeout * 2, cfg.busy_poll, k == 0))
            runs[k].update(_run(server, sleeping_generator_phases(cfg), reqs, cfg, gen_cpu, timeout, False, k == 0))
    finally:
        result["server_exit_code"] = server.stop()
    return runs


def _two_thread_runs(
    cfg: ApiBenchConfig, mv: ModelVersion, env: dict[str, str], timeout: float, result: dict[str, Any]
) -> list[Runs]:
    """The unpinned server with 2 spinning ONNX Runtime threads: `cfg.repeat` passes of the big-batch phases."""
    big = cfg.big_batch
    two: list[Runs] = [{} for _ in range(cfg.repeat)]
    env2 = {
        **env,
        "NECKHEAD_ORT_INTRA_OP_THREADS": "2",
        "NECKHEAD_ORT_ALLOW_SPINNING": "true",
        "NECKHEAD_INLINE_MAX_BATCH": str(big),
    }
    result["server2_settings"] = {
        "ort_intra_op_threads": 2,
        "ort_allow_spinning": True,
        "inline_max_batch": big,
        "cpu": None,
        "access_log": cfg.access_log,
        "generator": "sleeping (its polling would take the core ONNX Runtime spins on)",
    }
    print(f"  again with 2 spinning ONNX Runtime threads (both cores) for batch {big} ...", file=sys.stderr)
    server2 = _start(cfg, env2, None)
    try:
        reqs2 = build_requests(_info(server2, mv.name), server2.port, big, np.random.default_rng(0))
        for k in range(cfg.repeat):
            two[k] = _run(server2, two_thread_phases(cfg), reqs2, cfg, None, timeout * 2, False, k == 0)
    finally:
        result["server2_exit_code"] = server2.stop()
    return two


def _judge_quiet(machine: dict[str, Any], jiffies0: tuple[float, float, float], wall0: float) -> None:
    """The CPU share other processes and the hypervisor took since `jiffies0`; `quiet` when both were small."""
    busy0, own0, steal0 = jiffies0
    busy1, own1, steal1 = _busy_jiffies()
    cpu_s = max(1e-9, (time.monotonic() - wall0) * (os.cpu_count() or 1))
    foreign, steal = max(0.0, (busy1 - busy0) - (own1 - own0)) / cpu_s, (steal1 - steal0) / cpu_s
    machine.update(
        {
            "foreign_cpu_share": round(foreign, 4),
            "steal_share": round(steal, 4),
            "quiet": foreign < 0.05 and steal < 0.02,
        }
    )
    if not machine["quiet"]:
        print(
            f"  warning: other processes used {100 * foreign:.0f} % and the hypervisor stole {100 * steal:.0f} % "
            "of the CPUs during the run: these are not the figures of a quiet machine",
            file=sys.stderr,
        )
