"""Atomic local file writes: all of the new content at the path, or the old file untouched, and no temporary left.

The one helper every layer uses (the model core, the dataset core, model cards, the trainer, the services): this
module is stdlib-only and sits outside the layers contract, so any package may import it.

How: the bytes go to a temporary file with a unique name (`tempfile.mkstemp`) in the target's directory, are
fsynced (unless `fsync=False`), get the final permissions, and the temporary is renamed over the target
(`os.replace`, atomic on POSIX and Windows within one file system). On any failure, KeyboardInterrupt and other
BaseExceptions included, the temporary is removed and the exception propagates; the previous file (if any) is as it
was. Two writers of the same path never mix: each writes its own temporary, and the last rename wins whole.

Temporary names are `.<name>.tmp-<random>` (they contain `TMP_MARK`), hidden from directory listings that skip
dotfiles and recognisable by `neckhead.data.storage` as leftovers of a killed writer.

For local paths only: a remote (fsspec) store has its own atomic PUT (see `neckhead.data.storage.Storage`).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["DEFAULT_MODE", "TMP_MARK", "atomic_write", "temp_name_prefix", "write_bytes_atomic", "write_text_atomic"]

TMP_MARK = ".tmp-"
DEFAULT_MODE = 0o644
"""Permissions of a written file (mkstemp creates 0600; a model, a card or a shard is meant to be read by others)."""


def temp_name_prefix(path: str | os.PathLike[str]) -> str:
    """The prefix of every temporary used to write `path`: `.<name>.tmp-`."""
    return f".{Path(path).name}{TMP_MARK}"


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str], *, fsync: bool = True, mode: int = DEFAULT_MODE, make_parents: bool = False
) -> Iterator[BinaryIO]:
    """A binary file to write into; on a clean exit of the block it replaces `path` atomically.

    If the block raises (anything, BaseException included), the temporary is removed, `path` is left as it was,
    and the exception propagates. `make_parents` creates missing parent directories first.
    """
    target = Path(path)
    if make_parents:
        target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=temp_name_prefix(target))
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(
    path: str | os.PathLike[str],
    data: bytes | bytearray | memoryview,
    *,
    fsync: bool = True,
    mode: int = DEFAULT_MODE,
    make_parents: bool = False,
) -> None:
    """All of `data` at `path`, or `path` untouched (see the module doc)."""
    with atomic_write(path, fsync=fsync, mode=mode, make_parents=make_parents) as fh:
        fh.write(data)


def write_text_atomic(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str = "utf-8",
    fsync: bool = True,
    mode: int = DEFAULT_MODE,
    make_parents: bool = False,
) -> None:
    """All of `text` (encoded with `encoding`, newlines as given) at `path`, or `path` untouched."""
    write_bytes_atomic(path, text.encode(encoding), fsync=fsync, mode=mode, make_parents=make_parents)
