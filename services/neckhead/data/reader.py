"""Read a dataset: the manifest, each shard (memory-mapped on a local disk), or whole fields for training."""

from __future__ import annotations

import io
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from neckhead.data import manifest as mf
from neckhead.data import shard as shard_format
from neckhead.data.grid import GridSpec
from neckhead.data.split import SPLITS, split_codes
from neckhead.data.storage import Storage
from neckhead.errors import NeckheadError


class DatasetError(NeckheadError, ValueError):
    """The dataset is incomplete, corrupt or not what the caller asked for."""


class Dataset:
    """A finished (or partial) dataset written by `neckhead datagen`."""

    def __init__(self, url: str, allow_incomplete: bool = False) -> None:
        self.storage = Storage(url)
        try:
            self.manifest = mf.read_manifest(self.storage)
        except mf.ManifestError as exc:
            raise DatasetError(str(exc)) from exc
        self.grid = GridSpec.from_dict(self.manifest["grid"])
        self.job_id: str = self.manifest["job_id"]
        if self.manifest.get("status") == "complete":
            self.shards: list[dict[str, Any]] = list(self.manifest["shards"])
        else:
            self.shards = [rec for _, rec in sorted(mf.committed_shards(self.storage, self.job_id).items())]
            if not allow_incomplete:
                raise DatasetError(
                    f"{url}: dataset is {self.manifest.get('status')} ({len(self.shards)} of "
                    f"{self.grid.to_dict()['n_shards']} shards); finish it with `neckhead datagen "
                    f"resume {url}` or pass allow_incomplete"
                )

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("status") == "complete")

    @property
    def n_samples(self) -> int:
        return int(sum(rec["poses"] for rec in self.shards))

    @property
    def muscle_names(self) -> list[str]:
        names: list[str] = self.manifest["model"]["muscle_names"]
        return names

    def read_shard(self, record: dict[str, Any], mmap: bool = True) -> np.ndarray:
        rel = mf.shard_file(record["name"])
        path = self.storage.local_path(rel)
        if mmap and path is not None:
            arr: np.ndarray = np.load(path, mmap_mode="r", allow_pickle=False)
            return arr
        return shard_format.decode(self.storage.read_bytes(rel))

    def iter_shards(self, mmap: bool = True) -> Iterator[np.ndarray]:
        for record in self.shards:
            yield self.read_shard(record, mmap=mmap)

    def load(
        self, fields: Sequence[str] | None = None, split: str | None = None, statuses: Sequence[str] = ("feasible",)
    ) -> dict[str, np.ndarray]:
        """Concatenate fields over all shards (in memory), keeping the given statuses and split."""
        if split is not None and split not in SPLITS:
            raise DatasetError(f"unknown split {split!r}; choose {', '.join(SPLITS)}")
        codes = [code for code, name in shard_format.STATUS_NAMES.items() if name in statuses]
        if len(codes) != len(statuses):
            raise DatasetError(f"unknown status in {list(statuses)}; known: {list(shard_format.STATUS_NAMES.values())}")
        parts: dict[str, list[np.ndarray]] = {}
        for records in self.iter_shards():
            names = fields or records.dtype.names or ()
            keep = np.isin(records["status"], codes)
            if split is not None:
                keep &= split_codes(records["head_index"]) == SPLITS.index(split)
            for name in names:
                if name not in (records.dtype.names or ()):
                    raise DatasetError(f"unknown field {name!r}; fields: {', '.join(records.dtype.names or ())}")
                parts.setdefault(name, []).append(np.asarray(records[name][keep]))
        return {name: np.concatenate(chunks) for name, chunks in parts.items()}

    def verify(self) -> list[str]:
        """Check every shard's bytes against its recorded sha256; returns the problems found."""
        problems = []
        for record in self.shards:
            try:
                data = self.storage.read_bytes(mf.shard_file(record["name"]))
            except FileNotFoundError:
                problems.append(f"{record['name']}: file missing")
                continue
            if shard_format.sha256(data) != record["sha256"]:
                problems.append(f"{record['name']}: sha256 mismatch")
            else:
                arr = np.load(io.BytesIO(data), allow_pickle=False)
                if len(arr) != record["poses"]:
                    problems.append(f"{record['name']}: {len(arr)} rows, record says {record['poses']}")
        return problems
