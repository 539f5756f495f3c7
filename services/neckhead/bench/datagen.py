"""`neckhead bench datagen`: the whole `paper` grid through Celery and Redis, against the raw statics rate.

Phases, all in one run on the same machine:
1. raw rate: the shard computation alone (IK + statics + record arrays, no queue, no storage) on a sample of
   the grid's shards, in one process and in `workers` processes at once (the ideal the farm can reach);
2. the `paper` grid end to end: plan, enqueue, local workers, commit, manifest;
3. scaling: the `small` grid with 1 and with 2 worker processes (timed from the first task sent, workers ready);
4. the embedded farm (no broker) on the `small` grid, whose bytes must equal the Redis run's.
"""

from __future__ import annotations

import multiprocessing
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.report import check, verdict
from neckhead.biomech.model import builtin_model
from neckhead.biomech.statics import StaticOptimizer, StaticsSettings
from neckhead.data.grid import GRIDS, GridSpec, ShardPlan
from neckhead.data.reader import Dataset
from neckhead.datagen.coordinator import JobReport, run_job
from neckhead.datagen.core import JobSpec, ModelRef, compute_shard
from neckhead.datagen.settings import DatagenSettings


@dataclass(frozen=True)
class DatagenBenchConfig:
    broker_url: str = "redis://127.0.0.1:6379/0"
    workers: int = 2
    grid: str = "paper"
    scaling_grid: str = "small"
    raw_sample_shards: int = 8
    embedded_compare: bool = True
    keep_dir: Path | None = None
    """Keep the paper dataset here (default: a temporary directory, deleted)."""
    plot: Path | None = None


TARGETS = {"paper_wall_s": 300.0, "overhead_ratio": 1.15, "speedup_2_vs_1": 1.7}


def acceptance(result: dict[str, Any]) -> dict[str, Any]:
    """The farm's targets on a result (pure: the result dict in, checks out; a part that did not run is
    `not measured`, never a pass)."""
    farm, scaling, embedded = result.get("farm"), result.get("scaling"), result.get("embedded")
    grid = result.get("grid", {}).get("name")
    checks: dict[str, Any] = {}
    wall = farm.get("wall_s") if farm and grid == "paper" else None
    checks["paper_wall_s"] = check(
        None if wall is None else wall <= TARGETS["paper_wall_s"],
        target=TARGETS["paper_wall_s"],
        measured=wall,
        grid=grid,
    )
    ratio = farm.get("overhead_ratio") if farm else None
    checks["overhead_ratio"] = check(
        None if ratio is None else ratio <= TARGETS["overhead_ratio"], target=TARGETS["overhead_ratio"], measured=ratio
    )
    speedup = scaling.get("speedup_2_vs_1") if scaling else None
    checks["speedup_2_vs_1"] = check(
        None if speedup is None else speedup >= TARGETS["speedup_2_vs_1"],
        target=TARGETS["speedup_2_vs_1"],
        measured=speedup,
    )
    problems = farm.get("verify_problems") if farm else None
    checks["dataset_verifies"] = check(None if problems is None else not problems, target=[], measured=problems)
    identical = embedded.get("identical_to_redis_run") if embedded else None
    checks["embedded_identical"] = check(identical, target=True, measured=identical)
    checks["verdict"] = verdict(c for c in checks.values())
    return checks


def _sample(grid: GridSpec, n: int) -> list[ShardPlan]:
    plans = grid.shards()
    idx = np.linspace(0, len(plans) - 2, min(n, len(plans) - 1)).round().astype(int)  # skip the short last one
    return [plans[i] for i in idx]


def _raw_worker(args: tuple[str, list[int]]) -> tuple[int, float]:
    grid = GRIDS[args[0]]
    opt = StaticOptimizer(builtin_model(), StaticsSettings())
    plans = [grid.shard(i) for i in args[1]]
    compute_shard(opt, grid, plans[0])  # warm caches
    t0 = time.perf_counter()
    for plan in plans:
        compute_shard(opt, grid, plan)
    return sum(p.poses for p in plans), time.perf_counter() - t0


def raw_rates(grid_name: str, shards: list[ShardPlan], workers: int) -> dict[str, Any]:
    ids = [p.shard_id for p in shards]
    poses, seconds = _raw_worker((grid_name, ids))
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(workers) as pool:
        t0 = time.perf_counter()
        results = pool.map(_raw_worker, [(grid_name, ids)] * workers)
        parallel_wall = max(s for _, s in results)
        del t0
    parallel_poses = sum(p for p, _ in results)
    return {
        "sample_shards": ids,
        "sample_poses": poses,
        "serial_poses_per_s": poses / seconds,
        "parallel_processes": workers,
        "parallel_poses_per_s": parallel_poses / parallel_wall,
        "parallel_efficiency": parallel_poses / parallel_wall / (workers * poses / seconds),
    }


def _job(grid: GridSpec, out: Path, settings: DatagenSettings, workers: int, progress: bool) -> JobReport:
    model = builtin_model()
    spec = JobSpec(grid, ModelRef.of(model, None, None, None), StaticsSettings())
    return run_job(spec, model, str(out), settings, workers, show_progress=progress)


def _summary(report: JobReport) -> dict[str, Any]:
    d = report.to_dict()
    d.pop("timeline")
    return d


def run_datagen_bench(cfg: DatagenBenchConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    grid = GRIDS[cfg.grid]
    small = GRIDS[cfg.scaling_grid]
    redis_settings = DatagenSettings(broker_url=cfg.broker_url)
    work = Path(tempfile.mkdtemp(prefix="neckhead-bench-datagen-"))
    result: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "config": {k: str(v) if isinstance(v, Path) else v for k, v in cfg.__dict__.items()},
        "grid": grid.to_dict(),
    }
    try:
        log(f"raw statics rate on {cfg.raw_sample_shards} sample shards of {grid.name} ...")
        raw = raw_rates(grid.name, _sample(grid, cfg.raw_sample_shards), cfg.workers)
        result["raw"] = raw
        log(
            f"  {raw['serial_poses_per_s']:,.0f} poses/s in one process, {raw['parallel_poses_per_s']:,.0f} in "
            f"{cfg.workers}"
        )
        result["farm"], timeline = _farm_run(cfg, grid, raw, work, redis_settings, log)
        result["scaling"] = _scaling_runs(small, work, redis_settings, log)
        if cfg.embedded_compare:
            result["embedded"] = _embedded_run(small, work, result["scaling"], log)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result["summary"] = _bench_summary(result, grid)
    result["acceptance"] = acceptance(result)
    result["summary"]["verdict"] = result["acceptance"]["verdict"]
    if cfg.plot is not None:
        from neckhead.bench.plots import plot_datagen

        plot_datagen(result, timeline, cfg.plot)
        log(f"  plot: {cfg.plot}")
    return result


def _farm_run(
    cfg: DatagenBenchConfig,
    grid: GridSpec,
    raw: dict[str, Any],
    work: Path,
    redis_settings: DatagenSettings,
    log: Callable[[str], None],
) -> tuple[dict[str, Any], list[tuple[float, int]]]:
    """The whole grid through Celery on Redis, verified, against the raw rates; (its figures, its timeline)."""
    out = cfg.keep_dir or work / grid.name
    if cfg.keep_dir is not None and cfg.keep_dir.exists():
        shutil.rmtree(cfg.keep_dir)
    log(f"{grid.name} grid ({grid.n_poses:,} poses) through Celery + {redis_settings.broker_url} ...")
    report = _job(grid, out, redis_settings, cfg.workers, progress=True)
    problems = Dataset(str(out)).verify()
    ideal_parallel_s = grid.n_poses / raw["parallel_poses_per_s"]
    ideal_serial_s = grid.n_poses / (cfg.workers * raw["serial_poses_per_s"])
    farm = {
        **_summary(report),
        "overhead_ratio": report.wall_s / ideal_parallel_s,
        "overhead_ratio_vs_serial_rate": report.wall_s / ideal_serial_s,
        "ideal_s_at_parallel_raw_rate": ideal_parallel_s,
        "verify_problems": problems,
    }
    log(
        f"  wall {report.wall_s:.1f} s, {report.poses_per_s:,.0f} poses/s, overhead x"
        f"{farm['overhead_ratio']:.3f} (x{farm['overhead_ratio_vs_serial_rate']:.3f} vs "
        f"{cfg.workers} x the one-process rate); verify: {problems or 'ok'}"
    )
    if cfg.keep_dir is None:
        shutil.rmtree(out, ignore_errors=True)
    return farm, report.timeline


def _scaling_runs(
    small: GridSpec, work: Path, redis_settings: DatagenSettings, log: Callable[[str], None]
) -> dict[str, Any]:
    """The small grid with 1 and 2 worker processes: the speed-up."""
    scaling: dict[str, Any] = {"grid": small.name, "poses": small.n_poses}
    for n in (1, 2):
        log(f"{small.name} grid with {n} worker process(es) ...")
        r = _job(small, work / f"{small.name}-{n}", redis_settings, n, progress=False)
        scaling[f"workers_{n}"] = _summary(r)
        log(f"  {r.wall_s:.2f} s, {r.poses_per_s:,.0f} poses/s")
    scaling["speedup_2_vs_1"] = scaling["workers_1"]["wall_s"] / scaling["workers_2"]["wall_s"]
    scaling["speedup_2_vs_1_end_to_end"] = scaling["workers_1"]["end_to_end_s"] / scaling["workers_2"]["end_to_end_s"]
    log(f"  speed-up 2 vs 1: x{scaling['speedup_2_vs_1']:.2f}")
    return scaling


def _embedded_run(small: GridSpec, work: Path, scaling: dict[str, Any], log: Callable[[str], None]) -> dict[str, Any]:
    """The small grid on the embedded farm (2 processes): its shards against the 2-worker Redis run's."""
    embedded = DatagenSettings(broker_url=None, embedded_dir=work / "embedded")
    log(f"{small.name} grid on the embedded farm ...")
    r = _job(small, work / f"{small.name}-embedded", embedded, 2, progress=False)
    redis_shas = [s["sha256"] for s in Dataset(str(work / f"{small.name}-2")).shards]
    embedded_shas = [s["sha256"] for s in Dataset(str(work / f"{small.name}-embedded")).shards]
    out = {
        **_summary(r),
        "identical_to_redis_run": redis_shas == embedded_shas,
        "wall_ratio_vs_redis": r.wall_s / scaling["workers_2"]["wall_s"],
    }
    log(
        f"  {r.wall_s:.2f} s (x{out['wall_ratio_vs_redis']:.2f} the Redis run), identical: "
        f"{redis_shas == embedded_shas}"
    )
    return out


def _bench_summary(result: dict[str, Any], grid: GridSpec) -> dict[str, Any]:
    farm = result["farm"]
    return {
        "grid": grid.name,
        "poses": grid.n_poses,
        "wall_s": round(farm["wall_s"], 2),
        "end_to_end_s": round(farm["end_to_end_s"], 2),
        "poses_per_s": round(farm["poses_per_s"]),
        "raw_poses_per_s_one_process": round(result["raw"]["serial_poses_per_s"]),
        "raw_poses_per_s_parallel": round(result["raw"]["parallel_poses_per_s"]),
        "overhead_ratio": round(farm["overhead_ratio"], 4),
        "overhead_ratio_vs_serial_rate": round(farm["overhead_ratio_vs_serial_rate"], 4),
        "speedup_2_vs_1_workers": round(result["scaling"]["speedup_2_vs_1"], 3),
        "embedded_identical": result.get("embedded", {}).get("identical_to_redis_run"),
        "paper_days": 6.5,
        "speedup_vs_paper": round(6.5 * 86400 / farm["wall_s"]),
    }
