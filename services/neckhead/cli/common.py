"""Shared pieces of the commands: argument types, model args, up-front checks of paths, output files."""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from neckhead.atomic import write_text_atomic
from neckhead.errors import NeckheadError

if TYPE_CHECKING:
    from pydantic import ValidationError

    from neckhead.biomech.model import NeckModel


class CliError(NeckheadError):
    """A bad argument or an argument that does not fit the files it names."""


# --- argument types (argparse turns ArgumentTypeError into a usage error naming the flag) -------------------------


def _finite(value: str) -> float:
    try:
        number = float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from exc
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"must be finite, got {value!r}")
    return number


def _positive(value: str) -> float:
    number = _finite(value)
    if number <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value!r}")
    return number


def _non_negative(value: str) -> float:
    number = _finite(value)
    if number < 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got {value!r}")
    return number


def _int(value: str, minimum: int) -> int:
    try:
        number = int(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not an integer: {value!r}") from exc
    if number < minimum:
        raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {number}")
    return number


def _count(value: str) -> int:
    """An integer >= 1."""
    return _int(value, 1)


def _count0(value: str) -> int:
    """An integer >= 0."""
    return _int(value, 0)


def _port(value: str) -> int:
    number = _int(value, 1)
    if number > 65535:
        raise argparse.ArgumentTypeError(f"must be a TCP port (1..65535), got {number}")
    return number


# --- the model -----------------------------------------------------------------------------------------------------


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mjcf", type=Path, help="third-party MJCF instead of the built-in neck72")
    p.add_argument("--head-body", help="head body name in --mjcf")
    p.add_argument("--base-body", help="shoulder-base body name in --mjcf")


def _check_model_args(args: argparse.Namespace) -> None:
    """The model flags, without loading the model (which `_model` does, failing on unknown bodies)."""
    if args.mjcf is None:
        if args.head_body or args.base_body:
            raise CliError("--head-body and --base-body go with --mjcf")
        return
    if not args.head_body or not args.base_body:
        raise CliError("--mjcf needs --head-body and --base-body")
    if not args.mjcf.is_file():
        raise CliError(f"--mjcf: MJCF file not found: {args.mjcf}")


def _model(args: argparse.Namespace) -> NeckModel:
    from neckhead.biomech.model import load_model

    return load_model(args.mjcf, args.head_body, args.base_body)


# --- paths, checked before any work --------------------------------------------------------------------------------


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_out_file(path: Path, flag: str) -> None:
    """An output file: its directory exists and is writable; an existing file is replaced, a directory is not."""
    if path.is_dir():
        raise CliError(f"{flag}: {path} is a directory; give a file name")
    parent = path.absolute().parent
    if not parent.is_dir():
        raise CliError(f"{flag}: output directory does not exist: {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"{flag}: output directory is not writable: {parent}")
    if path.exists() and not os.access(path, os.W_OK):
        raise CliError(f"{flag}: {path} exists and is not writable")


def check_out_dir(path: Path, flag: str) -> None:
    """An output directory: a directory if it exists, else creatable (its nearest existing parent is writable)."""
    if path.exists():
        if not path.is_dir():
            raise CliError(f"{flag}: {path} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise CliError(f"{flag}: {path} is not writable")
        return
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise CliError(f"{flag}: cannot create {path}: {base} is not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise CliError(f"{flag}: cannot create {path}: {base} is not writable")


def is_nonempty_dir(path: Path) -> bool:
    return path.is_dir() and any(path.iterdir())


def check_dataset(ref: str | Path, flag: str) -> dict[str, Any]:
    """A dataset written by `neckhead datagen` (local or fsspec URL): its manifest, read without touching shards."""
    from neckhead.data.manifest import read_manifest
    from neckhead.data.storage import Storage

    try:
        return read_manifest(Storage(str(ref)))
    except NeckheadError as exc:
        raise CliError(f"{flag}: {exc}") from exc


def check_model_dir(path: Path, flag: str) -> None:
    """A model or run directory (model.onnx + model.json), or a model.onnx with its model.json beside it."""
    onnx, card = (path / "model.onnx", path / "model.json") if path.is_dir() else (path, path.with_name("model.json"))
    if not onnx.is_file():
        raise CliError(f"{flag}: no ONNX model at {onnx}")
    if not card.is_file():
        raise CliError(f"{flag}: no model card (model.json) beside {onnx}")


def settings_error(exc: ValidationError) -> CliError:
    """pydantic's report of invalid settings as one line: the first problem, with its field."""
    first = exc.errors()[0]
    where = ".".join(str(p) for p in first.get("loc", ()))
    more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
    message = str(first["msg"]).removeprefix("Value error, ")
    return CliError(f"invalid settings: {where + ': ' if where else ''}{message}{more}")


@contextmanager
def settings_checked() -> Iterator[None]:
    """Invalid settings (pydantic, from flags or NECKHEAD_* variables) as a CliError: also around imports, since
    the Celery app module reads its settings when imported."""
    from pydantic import ValidationError

    try:
        yield
    except ValidationError as exc:
        raise settings_error(exc) from exc


# --- output --------------------------------------------------------------------------------------------------------


def _write_atomic(path: Path, text: str) -> None:
    """Write next to the target and rename (`neckhead.atomic`), so a failure never leaves a partial file."""
    path = path.resolve()
    if not path.parent.is_dir():
        raise CliError(f"output directory does not exist: {path.parent}")
    write_text_atomic(path, text)


def _json_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def write_json(path: Path, obj: Any, *, allow_nan: bool = True) -> None:
    _write_atomic(path, json.dumps(obj, indent=2, default=_json_default, allow_nan=allow_nan) + "\n")
