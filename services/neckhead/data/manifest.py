"""The dataset manifest (DIR/manifest.json) and the per-shard commit records it is assembled from.

Layout of a dataset:
    manifest.json                 the contract: grid, model + anatomy hash, solver settings, shard list + sha256
    shards/shard-000123.npy       the samples of one task (written atomically)
    shards/shard-000123.json      its commit record (sha256, counts), written after the .npy: a shard exists
                                  once its record does
    deadletter/shard-000123.json  a shard given up after its attempts, with the reason
    runs/<run-id>.json            timing of each `datagen` / `resume` run (kept out of the manifest, which
                                  depends only on the job, so two runs of one job give identical bytes)
"""

from __future__ import annotations

import json
from typing import Any

from neckhead.data.storage import Storage
from neckhead.errors import NeckheadError

FORMAT = "neckhead.dataset/1"
MANIFEST = "manifest.json"
SHARDS = "shards"
DEAD_LETTERS = "deadletter"
RUNS = "runs"


class ManifestError(NeckheadError, ValueError):
    """A manifest or commit record that is missing, malformed or from another job."""


def dumps(obj: dict[str, Any]) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode()


def shard_file(name: str) -> str:
    return f"{SHARDS}/{name}.npy"


def shard_record_file(name: str) -> str:
    return f"{SHARDS}/{name}.json"


def dead_letter_file(name: str) -> str:
    return f"{DEAD_LETTERS}/{name}.json"


def read_manifest(storage: Storage) -> dict[str, Any]:
    if not storage.exists(MANIFEST):
        raise ManifestError(f"no {MANIFEST} in {storage.url}: not a neckhead dataset")
    try:
        manifest: dict[str, Any] = json.loads(storage.read_bytes(MANIFEST))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{storage.path(MANIFEST)} is not valid JSON: {exc}") from exc
    if not isinstance(manifest, dict):
        raise ManifestError(f"{storage.path(MANIFEST)} is not a JSON object")
    if manifest.get("format") != FORMAT:
        raise ManifestError(f"{storage.path(MANIFEST)}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    return manifest


def write_manifest(storage: Storage, manifest: dict[str, Any]) -> None:
    storage.write_atomic(MANIFEST, dumps(manifest))


def _records(
    storage: Storage, prefix: str, job_id: str, known: dict[int, dict[str, Any]] | None = None
) -> dict[int, dict[str, Any]]:
    out: dict[int, dict[str, Any]] = {}
    for name in storage.list(prefix):
        if not name.endswith(".json"):
            continue
        if known is not None:
            try:
                shard_id = int(name.removeprefix("shard-").removesuffix(".json"))
            except ValueError:
                shard_id = -1
            if shard_id in known:
                out[shard_id] = known[shard_id]
                continue
        try:
            rec = json.loads(storage.read_bytes(f"{prefix}/{name}"))
        except (json.JSONDecodeError, UnicodeDecodeError, FileNotFoundError):
            continue  # a record is written atomically; anything unreadable is not a commit
        if not isinstance(rec, dict) or rec.get("job_id") != job_id:
            continue
        recorded = rec.get("shard_id")
        if isinstance(recorded, int) and not isinstance(recorded, bool):
            out[recorded] = rec
    return out


def committed_shards(
    storage: Storage, job_id: str, known: dict[int, dict[str, Any]] | None = None
) -> dict[int, dict[str, Any]]:
    """shard id -> commit record, for every shard of this job whose data and record are in storage.

    Records in `known` (from an earlier call) are not read again: commits are immutable.
    """
    return _records(storage, SHARDS, job_id, known)


def dead_letters(storage: Storage, job_id: str) -> dict[int, dict[str, Any]]:
    return _records(storage, DEAD_LETTERS, job_id)
