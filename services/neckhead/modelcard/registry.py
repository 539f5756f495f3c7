"""The model registry: numbered, immutable versions of each named model in (local or mounted) shared storage.

Layout:
    ROOT/<name>/v1/model.onnx     the network
    ROOT/<name>/v1/model.json     its model card (the sha256 of model.onnx among it)
    ROOT/<name>/v2/...
    ROOT/<name>/.incoming-<hex>/  a registration in progress (ignored; left behind only by a crash)
    ROOT/<name>/promoted.json     the promoted version ({"name", "version", "promoted_utc"}), written atomically;
                                  absent until `promote` is first called

A version is copied into a temporary directory beside the versions, checked there, and renamed to `v<N>`: readers
never see a partial version, and a rename onto an existing version fails, so two registrations at once get
different numbers and an existing version is never overwritten.

References (`Registry.resolve`): "name" or "name:latest" (the newest version; with `promoted=True` a bare "name" is
the promoted version when one is set), "name@v3", or a path to a
directory holding model.onnx + model.json, or to a model.onnx with its model.json beside it. A reference is taken
as a path when it contains a path separator, starts with "." or "~", or ends with ".onnx"; so a local directory
`run1` is written `./run1`.

Torch-free and MuJoCo-free: the inference service imports this module.
"""

from __future__ import annotations

import builtins
import errno
import json
import os
import re
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from neckhead.atomic import write_bytes_atomic
from neckhead.errors import NeckheadError
from neckhead.modelcard.card import (
    CARD_FILE,
    ONNX_FILE,
    ModelCard,
    ModelCardError,
    read_card,
    utc_now,
    verify_onnx,
)

NAME_RE = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")
_VERSION_RE = re.compile(r"v([1-9][0-9]*)")
_REF_RE = re.compile(r"(?P<name>[^@:]+)(?:@v(?P<version>[1-9][0-9]*)|(?P<latest>:latest))?")
_INCOMING = ".incoming-"
PROMOTED_FILE = "promoted.json"
_MAX_TRIES = 1000


class RegistryError(NeckheadError, LookupError):
    """An unknown model or version, an invalid name or reference, or a model whose files do not agree."""


@dataclass(frozen=True)
class ModelVersion:
    """One model: its registry name and version (version None for a model outside the registry), files, card."""

    name: str
    version: int | None
    onnx_path: Path
    card_path: Path
    card: ModelCard = field(compare=False, repr=False)

    @property
    def ref(self) -> str:
        """A reference that resolves to this model again: "name@vN", or the directory of an unregistered one."""
        return f"{self.name}@v{self.version}" if self.version is not None else str(self.onnx_path.parent)


def check_name(name: str) -> str:
    if not isinstance(name, str) or NAME_RE.fullmatch(name) is None:
        raise RegistryError(
            f"invalid model name {name!r}: use 1 to 64 of a-z 0-9 . _ -, starting with a letter or digit"
        )
    return name


def _load(name: str, version: int | None, directory: Path, *, verify: bool) -> ModelVersion:
    card_path, onnx_path = directory / CARD_FILE, directory / ONNX_FILE
    if not card_path.is_file():
        raise RegistryError(f"no {CARD_FILE} in {directory}: a model is {ONNX_FILE} + {CARD_FILE}")
    if not onnx_path.is_file():
        raise RegistryError(f"no {ONNX_FILE} in {directory}: a model is {ONNX_FILE} + {CARD_FILE}")
    try:
        card = read_card(card_path)
        if verify:
            verify_onnx(card, onnx_path)
    except ModelCardError as exc:
        raise RegistryError(str(exc)) from exc
    return ModelVersion(name, version, onnx_path, card_path, card)


def _copy_synced(src: Path, dst: Path) -> None:
    with src.open("rb") as fin, dst.open("xb") as fout:
        shutil.copyfileobj(fin, fout, 1 << 20)
        fout.flush()
        os.fsync(fout.fileno())


class Registry:
    """Named, numbered model versions under `root` (created on the first registration)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def __repr__(self) -> str:
        return f"Registry({str(self.root)!r})"

    def _numbers(self, name: str) -> builtins.list[int]:
        """Every version number taken under `name` (any entry named v<N>), ascending."""
        directory = self.root / name
        if not directory.is_dir():
            return []
        taken = (_VERSION_RE.fullmatch(entry.name) for entry in directory.iterdir())
        return sorted(int(m.group(1)) for m in taken if m is not None)

    def _unknown(self, name: str) -> RegistryError:
        known = sorted(self.list())
        listing = f"known: {', '.join(known)}" if known else "the registry is empty"
        return RegistryError(f"no model named {name!r} in the registry at {self.root} ({listing})")

    def register(self, model_dir: Path, name: str) -> ModelVersion:
        """Copy model.onnx + model.json from `model_dir` into the next version of `name`; return that version.

        The copy is checked (card valid, sha256 of the ONNX file as the card says) before it becomes visible.
        """
        check_name(name)
        model_dir = Path(model_dir)
        _load(name, None, model_dir, verify=True)  # a clear error about the source, before anything is copied
        name_dir = self.root / name
        name_dir.mkdir(parents=True, exist_ok=True)
        incoming = name_dir / f"{_INCOMING}{uuid.uuid4().hex}"
        incoming.mkdir(mode=0o755)
        try:
            for filename in (ONNX_FILE, CARD_FILE):
                _copy_synced(model_dir / filename, incoming / filename)
                (incoming / filename).chmod(0o444)  # a version is immutable
            try:  # the copy is what gets registered: check it too (the source may change while it is copied)
                verify_onnx(read_card(incoming / CARD_FILE), incoming / ONNX_FILE)
            except ModelCardError as exc:
                raise RegistryError(
                    f"cannot register {model_dir} as {name!r}: its files changed while they were copied: {exc}"
                ) from exc
            for _ in range(_MAX_TRIES):
                numbers = self._numbers(name)
                version = (numbers[-1] if numbers else 0) + 1
                target = name_dir / f"v{version}"
                if target.exists():  # a file or an empty directory named v<N>: taken all the same
                    continue
                try:
                    os.rename(incoming, target)
                except OSError as exc:
                    if exc.errno in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR):
                        continue  # another registration took v<N> first: take the next number
                    raise
                return _load(name, version, target, verify=False)
            raise RegistryError(f"could not find a free version number for {name!r} under {name_dir}")
        finally:
            if incoming.exists():
                shutil.rmtree(incoming, ignore_errors=True)

    def _version_dirs(self, name: str) -> builtins.list[int]:
        check_name(name)
        found = [n for n in self._numbers(name) if (self.root / name / f"v{n}").is_dir()]
        if not found:
            raise self._unknown(name)
        return found

    def versions(self, name: str) -> builtins.list[ModelVersion]:
        """Every version of `name`, oldest first (cards read and validated; ONNX files not hashed)."""
        return [_load(name, n, self.root / name / f"v{n}", verify=False) for n in self._version_dirs(name)]

    def version(self, name: str, version: int) -> ModelVersion:
        """Version `version` of `name`, its ONNX file checked against its card."""
        known = self._version_dirs(name)  # raises for an unknown name
        if version not in known:
            raise RegistryError(f"model {name!r} has no v{version} (versions: {', '.join(f'v{n}' for n in known)})")
        return _load(name, version, self.root / name / f"v{version}", verify=True)

    def latest(self, name: str) -> ModelVersion:
        """The newest version of `name`, its ONNX file checked against its card."""
        newest = self._version_dirs(name)[-1]
        return _load(name, newest, self.root / name / f"v{newest}", verify=True)

    def promote(self, name: str, version: int) -> ModelVersion:
        """Make `version` of `name` its promoted version (what `serving` returns), persisted atomically.

        The version must exist and its ONNX file must match its card. Returns that version.
        """
        promoted = self.version(name, version)
        record = {"name": name, "version": version, "promoted_utc": utc_now()}
        write_bytes_atomic(self.root / name / PROMOTED_FILE, (json.dumps(record, sort_keys=True) + "\n").encode())
        return promoted

    def promoted(self, name: str) -> int | None:
        """The promoted version number of `name`, or None if none was ever promoted."""
        self._version_dirs(name)  # raises for an unknown name
        path = self.root / name / PROMOTED_FILE
        try:
            record = json.loads(path.read_bytes())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise RegistryError(f"unreadable promotion record {path}: {exc}") from exc
        number = record.get("version") if isinstance(record, dict) else None
        if not isinstance(number, int) or isinstance(number, bool) or number < 1 or record.get("name") != name:
            raise RegistryError(f"invalid promotion record {path}: {record!r}")
        if not (self.root / name / f"v{number}").is_dir():
            raise RegistryError(f"{path} promotes v{number} of {name!r}, which does not exist")
        return number

    def serving(self, name: str) -> ModelVersion:
        """The version of `name` to serve: the promoted one when set, else the newest; ONNX checked against its card."""
        number = self.promoted(name)
        return self.latest(name) if number is None else self.version(name, number)

    def resolve(self, ref: str | Path, *, promoted: bool = False) -> ModelVersion:
        """The model a reference names (see the module doc for the forms), its ONNX file checked against its card.

        With `promoted`, a bare name means `serving(name)` (the promoted version, else the newest); "name:latest"
        is always the newest.
        """
        if isinstance(ref, Path) or _looks_like_path(ref):
            return self._resolve_path(Path(ref).expanduser())
        match = _REF_RE.fullmatch(ref)
        if match is None:
            raise RegistryError(
                f"invalid model reference {ref!r}: use NAME, NAME:latest, NAME@vN, or a path to a "
                f"directory with {ONNX_FILE} + {CARD_FILE} or to a {ONNX_FILE}"
            )
        name = check_name(match.group("name"))
        if match.group("version") is not None:
            return self.version(name, int(match.group("version")))
        if promoted and match.group("latest") is None:
            return self.serving(name)
        return self.latest(name)

    def _resolve_path(self, path: Path) -> ModelVersion:
        if path.is_dir():
            directory = path
        elif path.suffix == ".onnx":
            if not path.is_file():
                raise RegistryError(f"no ONNX file at {path}")
            directory = path.parent
            if path.name != ONNX_FILE:  # a renamed network: its card is still the model.json beside it
                return self._from_files(path, directory / CARD_FILE)
        elif path.exists():
            raise RegistryError(f"{path} is neither a model directory nor a .onnx file")
        else:
            raise RegistryError(f"no such model directory or file: {path}")
        return self._from_files(directory / ONNX_FILE, directory / CARD_FILE)

    def _from_files(self, onnx_path: Path, card_path: Path) -> ModelVersion:
        if not card_path.is_file():
            raise RegistryError(f"no {CARD_FILE} beside {onnx_path} (looked for {card_path})")
        if not onnx_path.is_file():
            raise RegistryError(f"no {onnx_path.name} beside {card_path}")
        try:
            card = read_card(card_path)
            verify_onnx(card, onnx_path)
        except ModelCardError as exc:
            raise RegistryError(str(exc)) from exc
        name, version = card["name"], None
        registered = self._registered_as(onnx_path.parent)
        if registered is not None and onnx_path.name == ONNX_FILE:
            name, version = registered
        return ModelVersion(name, version, onnx_path, card_path, card)

    def _registered_as(self, directory: Path) -> tuple[str, int] | None:
        """(name, version) when `directory` is a version directory of this registry."""
        match = _VERSION_RE.fullmatch(directory.name)
        if match is None or NAME_RE.fullmatch(directory.parent.name) is None:
            return None
        try:
            same_root = directory.parent.parent.resolve() == self.root.resolve()
        except OSError:
            return None
        return (directory.parent.name, int(match.group(1))) if same_root else None

    def list(self) -> dict[str, builtins.list[int]]:
        """name -> its version numbers (ascending), for every name with at least one version."""
        if not self.root.is_dir():
            return {}
        out: dict[str, builtins.list[int]] = {}
        for entry in sorted(self.root.iterdir()):
            if entry.is_dir() and NAME_RE.fullmatch(entry.name) is not None:
                numbers = [n for n in self._numbers(entry.name) if (entry / f"v{n}").is_dir()]
                if numbers:
                    out[entry.name] = numbers
        return out


def _looks_like_path(ref: str) -> bool:
    return (
        os.sep in ref
        or (os.altsep is not None and os.altsep in ref)
        or ref.startswith((".", "~"))
        or ref.endswith(".onnx")
    )
