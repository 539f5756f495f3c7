"""Data generation, framework-free: plan a job, compute and commit one shard, assemble the manifest.

Celery tasks and the `neckhead datagen` command are thin wrappers around these functions, so a shard computed by
a worker on another machine, by the embedded farm or serially in a test gives the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from neckhead import __version__
from neckhead.biomech.ik import PoseRangeError
from neckhead.biomech.model import NeckModel, load_model
from neckhead.biomech.statics import StaticOptimizer, StaticsSettings, TiltSweep
from neckhead.data import manifest as mf
from neckhead.data import shard as shard_format
from neckhead.data import split
from neckhead.data.grid import LOAD_AXES, GridSpec, ShardPlan
from neckhead.data.storage import Storage, StorageError
from neckhead.errors import NeckheadError


class DatagenError(NeckheadError):
    """A user-facing data-generation error (bad output dir, job mismatch, unreachable broker...)."""


class JobMismatchError(DatagenError):
    """This worker cannot compute the job faithfully (e.g. its model differs from the job's)."""


@dataclass(frozen=True)
class ModelRef:
    """How a worker rebuilds the job's model, and the anatomy hash it must reproduce."""

    name: str
    anatomy_hash: str
    mjcf: str | None = None
    head_body: str | None = None
    base_body: str | None = None

    @classmethod
    def of(cls, model: NeckModel, mjcf: Path | None, head_body: str | None, base_body: str | None) -> ModelRef:
        return cls(model.name, model.anatomy_hash, str(mjcf.resolve()) if mjcf else None, head_body, base_body)

    @property
    def key(self) -> tuple[str | None, str | None, str | None]:
        return (self.mjcf, self.head_body, self.base_body)

    def load(self, cache: dict[tuple[str | None, str | None, str | None], NeckModel] | None = None) -> NeckModel:
        """Build the model (or take it from `cache`) and check that it is the job's."""
        if cache is not None and self.key in cache:
            model = cache[self.key]
        else:
            model = load_model(Path(self.mjcf) if self.mjcf else None, self.head_body, self.base_body)
            if cache is not None:
                cache[self.key] = model
        if model.anatomy_hash != self.anatomy_hash:
            raise JobMismatchError(
                f"this worker's model {model.name!r} has anatomy hash {model.anatomy_hash[:12]}, "
                f"the job's is {self.anatomy_hash[:12]}: run a worker with the job's version"
            )
        return model

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "anatomy_hash": self.anatomy_hash,
            "mjcf": self.mjcf,
            "head_body": self.head_body,
            "base_body": self.base_body,
        }


@dataclass(frozen=True)
class JobSpec:
    grid: GridSpec
    model: ModelRef
    solver: StaticsSettings

    @property
    def job_id(self) -> str:
        """Depends only on what determines the data (not on the model's path or the time)."""
        identity = {
            "grid": self.grid.to_dict(),
            "anatomy_hash": self.model.anatomy_hash,
            "solver": self.solver.to_dict(),
            "record": shard_format.FORMAT_VERSION,
        }
        return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_manifest(cls, manifest: dict[str, Any]) -> JobSpec:
        m = manifest["model"]
        ref = ModelRef(m["name"], m["anatomy_hash"], m.get("mjcf"), m.get("head_body"), m.get("base_body"))
        return cls(GridSpec.from_dict(manifest["grid"]), ref, StaticsSettings(**manifest["solver"]))


def load_fields(grid: GridSpec) -> tuple[str, ...]:
    """The record fields of the grid's load axes (none for a grid without: its shards keep today's layout)."""
    return tuple(axis.name for axis in grid.load_axes())


def plan_manifest(spec: JobSpec, model: NeckModel) -> dict[str, Any]:
    dtype = shard_format.record_dtype(model.n_muscles, model.mj.nq, load_fields(spec.grid))
    return {
        "format": mf.FORMAT,
        "job_id": spec.job_id,
        "status": "planned",
        "grid": spec.grid.to_dict(),
        "model": {
            **spec.model.to_dict(),
            "n_muscles": model.n_muscles,
            "nq": model.mj.nq,
            "muscle_names": list(model.muscle_names),
        },
        "solver": spec.solver.to_dict(),
        "record": {
            "format": shard_format.FORMAT_VERSION,
            "file": "npy structured array, one row per sample",
            "fields": [[name, str(dtype[name].base), list(dtype[name].shape)] for name in dtype.names or ()],
            "status_codes": {str(k): v for k, v in shard_format.STATUS_NAMES.items()},
        },
        "split": split.describe(),
        "neckhead_version": __version__,
        "shards": [],
        "totals": {},
        "dead_letters": [],
    }


def prepare_output(storage: Storage, spec: JobSpec, model: NeckModel) -> tuple[dict[str, Any], bool]:
    """The job's manifest in `storage`, created if new. Refuses a directory that holds anything else."""
    if storage.exists(mf.MANIFEST):
        try:
            existing = mf.read_manifest(storage)
        except mf.ManifestError as exc:
            raise DatagenError(f"{storage.url} holds a broken manifest, refusing to write into it: {exc}") from exc
        if existing.get("job_id") != spec.job_id:
            g = existing.get("grid", {})
            raise DatagenError(
                f"{storage.url} holds another job's data (job {existing.get('job_id')}, grid "
                f"{g.get('name')!r}, {g.get('n_poses')} poses, model "
                f"{existing.get('model', {}).get('name')!r}); choose an empty or new directory"
            )
        return existing, False
    if storage.exists("") and [n for n in storage.list("") if not n.startswith(".")]:
        raise DatagenError(f"{storage.url} is not empty and not a neckhead dataset; choose an empty or new directory")
    storage.check_writable()
    manifest = plan_manifest(spec, model)
    mf.write_manifest(storage, manifest)
    return manifest, True


def record_bytes(manifest: dict[str, Any]) -> int:
    model = manifest["model"]
    grid = GridSpec.from_dict(manifest["grid"])
    return int(shard_format.record_dtype(model["n_muscles"], model["nq"], load_fields(grid)).itemsize)


def compute_shard(opt: StaticOptimizer, grid: GridSpec, plan: ShardPlan) -> np.ndarray:
    """Every sample of the shard: IK + statics of each head pose at each condition (tilt x loads), in sample order."""
    model = opt.model
    fields = load_fields(grid)
    records = np.zeros(plan.poses, dtype=shard_format.record_dtype(model.n_muscles, model.mj.nq, fields))
    tilts = grid.tilts_rad()
    tilt_of, loads = grid.conditions()
    gravity_g = None if "gravity_g" not in fields else np.asarray(grid.gravity_g)
    k = grid.n_conditions
    for offset, head in enumerate(range(plan.head_start, plan.head_stop)):
        rows = records[offset * k : (offset + 1) * k]
        yaw, pitch = (float(v) for v in grid.head_angles_rad(head))
        rows["sample"] = head * k + np.arange(k)
        rows["head_index"] = head
        rows["tilt_index"] = tilt_of
        rows["yaw_rad"] = yaw
        rows["pitch_rad"] = pitch
        rows["shoulder_pitch_rad"] = tilts[tilt_of, 0]
        rows["shoulder_roll_rad"] = tilts[tilt_of, 1]
        for column, axis in enumerate(LOAD_AXES):
            if axis.name in fields:
                rows[axis.name] = loads[:, column]
        try:
            sweep = _sweep_conditions(opt, yaw, pitch, tilts, gravity_g, grid.tone)
        except PoseRangeError:
            rows["status"] = shard_format.STATUS_UNREACHABLE
            for name in (
                "head_yaw_world_rad",
                "head_pitch_world_rad",
                "residual_nm",
                "activations",
                "muscle_lengths_m",
                "qpos",
            ):
                rows[name] = math.nan
            continue
        rows["head_yaw_world_rad"] = sweep.head_yaw_world_rad
        rows["head_pitch_world_rad"] = sweep.head_pitch_world_rad
        rows["status"] = np.where(sweep.feasible, shard_format.STATUS_FEASIBLE, shard_format.STATUS_INFEASIBLE)
        rows["residual_nm"] = sweep.residual_nm
        rows["activations"] = sweep.activations
        rows["muscle_lengths_m"] = sweep.muscle_lengths
        rows["qpos"] = sweep.qpos
    return records


def _sweep_conditions(
    opt: StaticOptimizer,
    yaw: float,
    pitch: float,
    tilts: np.ndarray,
    gravity_g: np.ndarray | None,
    tones: tuple[float, ...],
) -> TiltSweep:
    """One head pose at every condition, in the grid's order (gravity magnitude, tone, tilt; the first slowest): one
    tilt sweep per tone, since a tone changes the QPs' cost and nothing else. A grid without the tone axis is the
    one sweep at tone 0, today's (bit-identical)."""
    if tones == (0.0,):
        return opt.solve_tilt_sweep(yaw, pitch, tilts, gravity_g)
    sweeps = [opt.solve_tilt_sweep(yaw, pitch, tilts, gravity_g, tone=tone) for tone in tones]
    n_g, n_tilts = 1 if gravity_g is None else len(gravity_g), len(tilts)

    def merged(name: str) -> np.ndarray:
        parts = [np.asarray(getattr(s, name)) for s in sweeps]
        rest = parts[0].shape[1:]
        stacked = np.stack([a.reshape(n_g, n_tilts, *rest) for a in parts], axis=1)  # (n_g, n_tones, n_tilts, ...)
        return stacked.reshape(n_g * len(tones) * n_tilts, *rest)

    first = sweeps[0]
    return TiltSweep(
        qpos=first.qpos,
        muscle_lengths=first.muscle_lengths,
        activations=merged("activations"),
        residual_nm=merged("residual_nm"),
        feasible=merged("feasible"),
        head_yaw_world_rad=merged("head_yaw_world_rad"),
        head_pitch_world_rad=merged("head_pitch_world_rad"),
    )


def commit_shard(storage: Storage, job_id: str, plan: ShardPlan, records: np.ndarray) -> dict[str, Any]:
    """Write the shard, then its commit record; both atomically, so a shard is all there or not at all."""
    data = shard_format.encode(records)
    record = {
        "job_id": job_id,
        "shard_id": plan.shard_id,
        "name": plan.name,
        "head_start": plan.head_start,
        "head_stop": plan.head_stop,
        "poses": plan.poses,
        "bytes": len(data),
        "sha256": shard_format.sha256(data),
        **shard_format.status_counts(records),
    }
    storage.write_atomic(mf.shard_file(plan.name), data)
    storage.write_atomic(mf.shard_record_file(plan.name), mf.dumps(record))
    return record


def read_commit(storage: Storage, job_id: str, plan: ShardPlan) -> dict[str, Any] | None:
    rel = mf.shard_record_file(plan.name)
    if not storage.exists(rel) or not storage.exists(mf.shard_file(plan.name)):
        return None
    try:
        record: dict[str, Any] = json.loads(storage.read_bytes(rel))
    except (json.JSONDecodeError, FileNotFoundError):
        return None
    return record if record.get("job_id") == job_id else None


def missing_shards(storage: Storage, manifest: dict[str, Any]) -> list[ShardPlan]:
    """The shards that storage lacks (dead-lettered ones included: resume retries them)."""
    grid = GridSpec.from_dict(manifest["grid"])
    done = mf.committed_shards(storage, manifest["job_id"])
    return [plan for plan in grid.shards() if plan.shard_id not in done]


def finalize(storage: Storage, manifest: dict[str, Any]) -> dict[str, Any]:
    """Assemble the manifest from the commit records and dead letters in storage, and write it.

    Also removes temporaries that killed writers left behind (never visible to readers, but they take space).
    """
    job_id = manifest["job_id"]
    storage.remove_temporaries(mf.SHARDS)
    grid = GridSpec.from_dict(manifest["grid"])
    done = mf.committed_shards(storage, job_id)
    dead = mf.dead_letters(storage, job_id)
    shards = [{k: v for k, v in done[i].items() if k != "job_id"} for i in sorted(done)]
    totals = {
        "shards": len(grid.shards()),
        "shards_committed": len(shards),
        "poses": grid.n_poses,
        "poses_committed": sum(s["poses"] for s in shards),
        **{name: sum(s[name] for s in shards) for name in shard_format.STATUS_NAMES.values()},
        "bytes": sum(s["bytes"] for s in shards),
    }
    out = dict(manifest)
    out["shards"] = shards
    out["totals"] = totals
    out["dead_letters"] = [{k: v for k, v in dead[i].items() if k != "job_id"} for i in sorted(dead) if i not in done]
    out["status"] = "complete" if len(shards) == totals["shards"] else "incomplete"
    mf.write_manifest(storage, out)
    return out


def write_dead_letter(
    storage: Storage, job_id: str, plan: ShardPlan, attempts: int, reason: str, error: str
) -> dict[str, Any]:
    record = {
        "job_id": job_id,
        "shard_id": plan.shard_id,
        "name": plan.name,
        "attempts": attempts,
        "reason": reason,
        "error": error,
    }
    storage.write_atomic(mf.dead_letter_file(plan.name), mf.dumps(record))
    return record


def clear_dead_letters(storage: Storage, plans: list[ShardPlan]) -> None:
    for plan in plans:
        storage.delete(mf.dead_letter_file(plan.name))


# --- the worker side ---


class ProgressSink(Protocol):
    """Where workers report; Redis on a farm, SQLite for the embedded default (see datagen.progress)."""

    def begin_attempt(self, job_id: str, shard_id: int, worker: str, ttl_s: float) -> int: ...
    def end_attempt(self, job_id: str, shard_id: int) -> None: ...
    def mark_done(self, job_id: str, shard_id: int, poses: int) -> None: ...
    def mark_dead(self, job_id: str, shard_id: int, reason: str) -> None: ...
    def note_error(self, job_id: str, shard_id: int, error: str) -> None: ...
    def last_error(self, job_id: str, shard_id: int) -> str | None: ...


@dataclass
class _LoadedJob:
    manifest: dict[str, Any]
    spec: JobSpec
    optimizer: StaticOptimizer


class ShardRunner:
    """One per worker process: caches each job's manifest and model, runs shards exactly once in effect."""

    def __init__(
        self,
        max_attempts: int,
        attempt_ttl_s: float,
        worker: str,
        fsync: bool = True,
        before_compute: Callable[[int], None] | None = None,
    ) -> None:
        self.max_attempts = max_attempts
        self.attempt_ttl_s = attempt_ttl_s
        self.worker = worker
        self.fsync = fsync
        self.before_compute = before_compute
        self._jobs: dict[tuple[str, str], _LoadedJob] = {}
        self._models: dict[tuple[str | None, str | None, str | None], NeckModel] = {}

    def warm_up(self) -> None:
        """Build the built-in model now (at worker start), not inside the first task."""
        self._models[(None, None, None)] = load_model()

    def _job(self, storage: Storage, job_id: str) -> _LoadedJob:
        key = (storage.url, job_id)
        if key not in self._jobs:
            manifest = mf.read_manifest(storage)
            if manifest["job_id"] != job_id:
                raise JobMismatchError(f"{storage.url} now holds job {manifest['job_id']}, not {job_id}")
            spec = JobSpec.from_manifest(manifest)
            self._jobs[key] = _LoadedJob(manifest, spec, StaticOptimizer(spec.model.load(self._models), spec.solver))
        return self._jobs[key]

    def run(
        self,
        progress: ProgressSink,
        storage_url: str,
        job_id: str,
        shard_id: int,
        head_range: tuple[int, int] | None = None,
        transient: tuple[type[BaseException], ...] = (),
    ) -> dict[str, Any]:
        """Compute and commit one shard; skip it if committed; dead-letter it after too many attempts.

        `transient` errors (storage, time limits) propagate so the queue retries; any other error is deterministic
        for this shard and dead-letters it at once, unless the shard was committed already: an error of the
        bookkeeping after the commit (the broker's `mark_done`) propagates too, and the retry finds the commit.
        """
        storage = Storage(storage_url, fsync=self.fsync)
        try:
            job = self._job(storage, job_id)
        except (JobMismatchError, mf.ManifestError) as exc:
            # This worker cannot do the job at all; count it as a failed attempt so the shard is dead-lettered
            # with the reason rather than bounced between workers forever.
            attempt = progress.begin_attempt(job_id, shard_id, self.worker, self.attempt_ttl_s)
            progress.end_attempt(job_id, shard_id)
            error = f"{type(exc).__name__}: {exc}"
            progress.note_error(job_id, shard_id, error)
            write_dead_letter(storage, job_id, ShardPlan(shard_id, 0, 0, 0), attempt, "error", error)
            progress.mark_dead(job_id, shard_id, "error")
            return {"shard": shard_id, "status": "dead-lettered", "error": error}
        plan = job.spec.grid.shard(shard_id)
        if read_commit(storage, job_id, plan) is not None:
            progress.mark_done(job_id, shard_id, plan.poses)
            return {"shard": plan.name, "status": "already committed"}
        attempt = progress.begin_attempt(job_id, shard_id, self.worker, self.attempt_ttl_s)
        committed = False
        try:
            if attempt > self.max_attempts:
                error = progress.last_error(job_id, shard_id) or "the worker process died during every attempt"
                write_dead_letter(storage, job_id, plan, attempt - 1, "attempts exhausted", error)
                progress.mark_dead(job_id, shard_id, "attempts exhausted")
                return {"shard": plan.name, "status": "dead-lettered", "attempts": attempt - 1}
            if head_range is not None and tuple(head_range) != (plan.head_start, plan.head_stop):
                raise JobMismatchError(
                    f"{plan.name}: the task asks for head poses {tuple(head_range)}, the job's "
                    f"plan says {(plan.head_start, plan.head_stop)}"
                )
            if self.before_compute is not None:
                self.before_compute(shard_id)
            t0 = time.perf_counter()
            records = compute_shard(job.optimizer, job.spec.grid, plan)
            record = commit_shard(storage, job_id, plan, records)
            committed = True
            progress.mark_done(job_id, shard_id, plan.poses)
            return {
                "shard": plan.name,
                "status": "committed",
                "attempt": attempt,
                "poses": plan.poses,
                "seconds": round(time.perf_counter() - t0, 4),
                "feasible": record["feasible"],
            }
        except (*transient, StorageError) as exc:  # type: ignore[misc]  # a tuple of exception types
            progress.note_error(job_id, shard_id, f"{type(exc).__name__}: {exc}")
            raise
        except Exception as exc:
            if committed:
                # The shard is in storage; only the bookkeeping after it failed (Redis went away at mark_done).
                # Not the shard's fault: back to the queue, whose retry finds the commit and marks it done.
                raise
            error = f"{type(exc).__name__}: {exc}"
            progress.note_error(job_id, shard_id, error)
            write_dead_letter(storage, job_id, plan, attempt, "error", error)
            progress.mark_dead(job_id, shard_id, "error")
            return {"shard": plan.name, "status": "dead-lettered", "error": error}
        finally:
            progress.end_attempt(job_id, shard_id)


def serial_run(storage: Storage, manifest: dict[str, Any], model: NeckModel | None = None) -> dict[str, Any]:
    """Compute every missing shard in this process (no queue): the reference the farm must reproduce."""
    spec = JobSpec.from_manifest(manifest)
    opt = StaticOptimizer(model or spec.model.load(), spec.solver)
    for plan in missing_shards(storage, manifest):
        commit_shard(storage, manifest["job_id"], plan, compute_shard(opt, spec.grid, plan))
    return finalize(storage, manifest)
