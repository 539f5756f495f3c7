"""Dataset storage through fsspec: a local directory by default, any fsspec URL (s3://, gcs://, ...) otherwise.

Writes are atomic: on a local disk the bytes go to a temporary name beside the target, are fsynced and renamed;
on an object store a single PUT is atomic already. Readers therefore never see a partial file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import uuid
from pathlib import Path

import fsspec
from fsspec.implementations.local import LocalFileSystem

from neckhead.atomic import TMP_MARK, write_bytes_atomic
from neckhead.errors import NeckheadError

__all__ = ["TMP_MARK", "Storage", "StorageError"]


class StorageError(NeckheadError, OSError):
    """Storage refused an operation (unwritable, full, unreachable); retrying may help."""


class Storage:
    """A dataset root: relative paths below `url`."""

    def __init__(self, url: str | os.PathLike[str], fsync: bool = True) -> None:
        self.url = str(url)
        try:
            fs, root = fsspec.core.url_to_fs(self.url)
        except (ImportError, ValueError) as exc:
            raise StorageError(f"cannot open storage {self.url!r}: {exc}") from exc
        self.fs: fsspec.AbstractFileSystem = fs
        self.root = str(root).rstrip("/")
        self.fsync = fsync

    @property
    def is_local(self) -> bool:
        return isinstance(self.fs, LocalFileSystem)

    def path(self, rel: str) -> str:
        return f"{self.root}/{rel}" if rel else self.root

    def local_path(self, rel: str) -> Path | None:
        """The file's path on this machine (for memory-mapping), or None on a remote store."""
        return Path(self.path(rel)) if self.is_local else None

    def _fresh(self, path: str) -> str:
        """`path`, with what the store's client cached about it forgotten: s3fs caches listings, and other
        processes (the workers) write here, so a cached listing would hide their shards from the coordinator."""
        if not self.is_local:
            self.fs.invalidate_cache(path)
        return path

    def exists(self, rel: str = "") -> bool:
        try:
            return bool(self.fs.exists(self._fresh(self.path(rel))))
        except PermissionError as exc:
            raise StorageError(self._denied(exc)) from exc

    def _denied(self, exc: BaseException) -> str:
        where = f"the S3 bucket {self.root.split('/', 1)[0]!r}" if self.is_s3 else self.url
        hint = (
            ": check the credentials in the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_PROFILE)"
            if self.is_s3
            else ""
        )
        return f"{self.url}: access to {where} is denied{hint}: {exc}"

    def read_bytes(self, rel: str) -> bytes:
        try:
            data: bytes = self.fs.cat_file(self.path(rel))
        except FileNotFoundError:
            raise
        except OSError as exc:
            raise StorageError(f"cannot read {self.path(rel)}: {exc}") from exc
        return data

    def list(self, prefix: str) -> list[str]:
        """File names directly under `prefix` (not temporaries), sorted."""
        base = self._fresh(self.path(prefix))
        if not self.fs.exists(base):
            return []
        names = [p.rstrip("/").rsplit("/", 1)[-1] for p in self.fs.ls(base, detail=False)]
        return sorted(n for n in names if TMP_MARK not in n)

    def remove_temporaries(self, prefix: str) -> int:
        """Delete what interrupted writes left under `prefix` (a writer killed mid-write); returns how many."""
        base = self._fresh(self.path(prefix))
        if not self.fs.exists(base):
            return 0
        stale = [p for p in self.fs.ls(base, detail=False) if TMP_MARK in p.rstrip("/").rsplit("/", 1)[-1]]
        for path in stale:
            with contextlib.suppress(FileNotFoundError):
                self.fs.rm(path)
        return len(stale)

    def makedirs(self, rel: str) -> None:
        try:
            self.fs.makedirs(self.path(rel), exist_ok=True)
        except OSError as exc:
            raise StorageError(f"cannot create {self.path(rel)}: {exc}") from exc

    def write_atomic(self, rel: str, data: bytes) -> None:
        """Write all of `data` or nothing under `rel`.

        Local: `neckhead.atomic.write_bytes_atomic` (a unique temporary beside the target, renamed over it). A
        remote store (s3://, memory://, ...) keeps its own path: one PUT, which object stores make atomic.
        """
        target = self.path(rel)
        if not self.is_local:
            try:
                self.fs.pipe_file(target, data)
            except OSError as exc:
                raise StorageError(f"cannot write {target}: {exc}") from exc
            return
        try:
            write_bytes_atomic(target, data, fsync=self.fsync, make_parents=True)
        except OSError as exc:
            reason = "storage is full" if exc.errno == errno.ENOSPC else str(exc)
            raise StorageError(f"cannot write {target}: {reason}") from exc

    def delete(self, rel: str) -> None:
        try:
            if self.fs.exists(self.path(rel)):
                self.fs.rm(self.path(rel))
        except OSError as exc:
            raise StorageError(f"cannot delete {self.path(rel)}: {exc}") from exc

    @property
    def is_s3(self) -> bool:
        protocol = self.fs.protocol
        return bool({"s3", "s3a"} & set((protocol,) if isinstance(protocol, str) else protocol))

    def check_reachable(self) -> None:
        """On S3, the bucket exists and these credentials may use it (a HeadBucket), so a missing bucket or bad
        credentials are one clear error before any work is queued, never a bucket created by `makedirs`.
        Credentials come only from the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_PROFILE, ...;
        AWS_ENDPOINT_URL_S3 for an S3-compatible server), as botocore reads them."""
        if not self.is_s3:
            return
        bucket = self.root.split("/", 1)[0]
        try:
            self.fs.call_s3("head_bucket", Bucket=bucket)
        except FileNotFoundError as exc:
            raise StorageError(
                f"{self.url}: the S3 bucket {bucket!r} does not exist; create it first (neckhead never creates buckets)"
            ) from exc
        except PermissionError as exc:
            raise StorageError(self._denied(exc)) from exc
        except Exception as exc:  # botocore's NoCredentialsError, EndpointConnectionError, ...: not OSErrors
            raise StorageError(f"{self.url}: cannot reach the S3 bucket {bucket!r}: {exc}") from exc

    def check_writable(self) -> None:
        """Create and remove a probe file; raises StorageError with the reason."""
        self.check_reachable()
        probe = f".neckhead-probe-{uuid.uuid4().hex}"
        self.makedirs("")
        self.write_atomic(probe, b"probe")
        self.delete(probe)

    def free_bytes(self) -> int | None:
        """Free space on a local disk; None where the store does not say."""
        if not self.is_local:
            return None
        path = Path(self.root)
        while not path.exists() and path != path.parent:
            path = path.parent
        return shutil.disk_usage(path).free
