"""The model registry: numbered, immutable versions of each named model in shared storage (a local or mounted
directory, or any fsspec URL: `s3://bucket/prefix` through s3fs).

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

On an object store (no rename) a version is its two objects, written with create-only PUTs (S3's
`If-None-Match: *`; other fsspec stores check first): model.onnx first, model.json last, and a version exists once
its model.json does. A registration that finds v<N>/model.onnx taken takes the next number, so an existing version
is never overwritten there either. Credentials come only from the environment (AWS_ACCESS_KEY_ID,
AWS_SECRET_ACCESS_KEY, AWS_PROFILE; AWS_ENDPOINT_URL_S3 for an S3-compatible server), as botocore reads them;
`Registry.check` turns a missing bucket or refused credentials into one RegistryError before any work starts.

References (`Registry.resolve`): "name" or "name:latest" (the newest version; with `promoted=True` a bare "name" is
the promoted version when one is set), "name@v3", or a path to a
directory holding model.onnx + model.json, or to a model.onnx with its model.json beside it. A reference is taken
as a path when it contains a path separator, starts with "." or "~", or ends with ".onnx"; so a local directory
`run1` is written `./run1`. A URL (`s3://bucket/models/run1`, `.../model.onnx`) is a model outside the registry
on that store.

Torch-free and MuJoCo-free: the inference service imports this module.
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import json
import os
import re
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from neckhead.atomic import write_bytes_atomic
from neckhead.errors import NeckheadError
from neckhead.modelcard.card import (
    CARD_FILE,
    ONNX_FILE,
    ModelCard,
    ModelCardError,
    card_from_json,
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
    """One model: its registry name and version (version None for a model outside the registry), files, card.

    `onnx_path` and `card_path` are the files on this machine (a local registry); on an object store they are the
    objects' URLs as paths, and `read_onnx` is how to get the network (ONNX Runtime loads it from bytes)."""

    name: str
    version: int | None
    onnx_path: Path
    card_path: Path
    card: ModelCard = field(compare=False, repr=False)
    onnx_url: str = ""
    """Where the network is: its local path, or its URL on an object store (s3://...)."""
    fs: Any = field(default=None, compare=False, repr=False)
    """The fsspec filesystem of a remote model (None: a local file)."""

    def __post_init__(self) -> None:
        if not self.onnx_url:
            object.__setattr__(self, "onnx_url", str(self.onnx_path))

    @property
    def is_remote(self) -> bool:
        return self.fs is not None

    @property
    def ref(self) -> str:
        """A reference that resolves to this model again: "name@vN", or the directory of an unregistered one."""
        if self.version is not None:
            return f"{self.name}@v{self.version}"
        return self.onnx_url.rsplit("/", 1)[0] if self.is_remote else str(self.onnx_path.parent)

    def read_onnx(self) -> bytes:
        """The network's bytes, wherever it is stored (OSError when it cannot be read)."""
        if self.fs is None:
            return self.onnx_path.read_bytes()
        data: bytes = self.fs.cat_file(_strip(self.onnx_url))
        return data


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
    """Named, numbered model versions under `root` (created on the first registration): a local directory, or an
    fsspec URL such as `s3://bucket/prefix` (see the module doc)."""

    def __init__(self, root: Path | str) -> None:
        self.url = str(root)
        self._remote: _Remote | None = _Remote.open(self.url) if is_url(root) else None
        self._root = Path(root) if self._remote is None else None

    @property
    def root(self) -> Path:
        """The registry's directory on this machine; a RegistryError for a registry on an object store (`url`)."""
        if self._root is None:
            raise RegistryError(f"the registry at {self.url} is on an object store: it has no local directory")
        return self._root

    @property
    def is_remote(self) -> bool:
        return self._remote is not None

    def __repr__(self) -> str:
        return f"Registry({self.url!r})"

    def check(self) -> None:
        """Fail fast (one RegistryError) when the registry's store cannot be used: on S3, a missing bucket or
        refused credentials; locally, a root that exists but is not a directory. Nothing is created."""
        if self._remote is not None:
            self._remote.check()
        elif self.root.exists() and not self.root.is_dir():
            raise RegistryError(f"the registry at {self.root} is not a directory")

    def _numbers(self, name: str) -> builtins.list[int]:
        """Every version number taken under `name` (any entry named v<N>), ascending."""
        if self._remote is not None:
            return self._remote.numbers(name, committed=False)
        directory = self.root / name
        if not directory.is_dir():
            return []
        taken = (_VERSION_RE.fullmatch(entry.name) for entry in directory.iterdir())
        return sorted(int(m.group(1)) for m in taken if m is not None)

    def _unknown(self, name: str) -> RegistryError:
        known = sorted(self.list())
        listing = f"known: {', '.join(known)}" if known else "the registry is empty"
        return RegistryError(f"no model named {name!r} in the registry at {self.url} ({listing})")

    def _at(self, name: str, version: int, *, verify: bool) -> ModelVersion:
        if self._remote is not None:
            return self._remote.load(name, version, verify=verify)
        return _load(name, version, self.root / name / f"v{version}", verify=verify)

    def register(self, model_dir: Path, name: str) -> ModelVersion:
        """Copy model.onnx + model.json from `model_dir` into the next version of `name`; return that version.

        The copy is checked (card valid, sha256 of the ONNX file as the card says) before it becomes visible.
        """
        check_name(name)
        model_dir = Path(model_dir)
        _load(name, None, model_dir, verify=True)  # a clear error about the source, before anything is copied
        if self._remote is not None:
            return self._remote.register(model_dir, name)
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
        if self._remote is not None:
            found = self._remote.numbers(name, committed=True)
        else:
            found = [n for n in self._numbers(name) if (self.root / name / f"v{n}").is_dir()]
        if not found:
            raise self._unknown(name)
        return found

    def versions(self, name: str) -> builtins.list[ModelVersion]:
        """Every version of `name`, oldest first (cards read and validated; ONNX files not hashed)."""
        return [self._at(name, n, verify=False) for n in self._version_dirs(name)]

    def version(self, name: str, version: int) -> ModelVersion:
        """Version `version` of `name`, its ONNX file checked against its card."""
        known = self._version_dirs(name)  # raises for an unknown name
        if version not in known:
            raise RegistryError(f"model {name!r} has no v{version} (versions: {', '.join(f'v{n}' for n in known)})")
        return self._at(name, version, verify=True)

    def latest(self, name: str) -> ModelVersion:
        """The newest version of `name`, its ONNX file checked against its card."""
        return self._at(name, self._version_dirs(name)[-1], verify=True)

    def promote(self, name: str, version: int) -> ModelVersion:
        """Make `version` of `name` its promoted version (what `serving` returns), persisted atomically.

        The version must exist and its ONNX file must match its card. Returns that version.
        """
        promoted = self.version(name, version)
        record = {"name": name, "version": version, "promoted_utc": utc_now()}
        data = (json.dumps(record, sort_keys=True) + "\n").encode()
        if self._remote is not None:
            self._remote.put(f"{name}/{PROMOTED_FILE}", data)  # one PUT: atomic on an object store
        else:
            write_bytes_atomic(self.root / name / PROMOTED_FILE, data)
        return promoted

    def promoted(self, name: str) -> int | None:
        """The promoted version number of `name`, or None if none was ever promoted."""
        known = self._version_dirs(name)  # raises for an unknown name
        if self._remote is not None:
            path = self._remote.url_of(f"{name}/{PROMOTED_FILE}")
            raw = self._remote.get(f"{name}/{PROMOTED_FILE}", missing_ok=True)
            if raw is None:
                return None
        else:
            path = str(self.root / name / PROMOTED_FILE)
            try:
                raw = Path(path).read_bytes()
            except FileNotFoundError:
                return None
            except OSError as exc:
                raise RegistryError(f"unreadable promotion record {path}: {exc}") from exc
        try:
            record = json.loads(raw)
        except ValueError as exc:
            raise RegistryError(f"unreadable promotion record {path}: {exc}") from exc
        number = record.get("version") if isinstance(record, dict) else None
        if not isinstance(number, int) or isinstance(number, bool) or number < 1 or record.get("name") != name:
            raise RegistryError(f"invalid promotion record {path}: {record!r}")
        if number not in known:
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
        if isinstance(ref, str) and is_url(ref):
            return _Remote.open(ref).load_url(ref)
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
        if match is None or NAME_RE.fullmatch(directory.parent.name) is None or self._root is None:
            return None
        try:
            same_root = directory.parent.parent.resolve() == self.root.resolve()
        except OSError:
            return None
        return (directory.parent.name, int(match.group(1))) if same_root else None

    def list(self) -> dict[str, builtins.list[int]]:
        """name -> its version numbers (ascending), for every name with at least one version."""
        if self._remote is not None:
            return self._remote.list()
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


def is_url(location: str | os.PathLike[str]) -> bool:
    """True for an fsspec URL of a store other than this machine's disk (s3://..., memory://...)."""
    if not isinstance(location, str) or "://" not in location:
        return False
    return location.split("://", 1)[0].lower() not in ("file", "local")


def _strip(url: str) -> str:
    """An fsspec URL as its filesystem's path ("s3://b/k" -> "b/k")."""
    return url.split("://", 1)[1] if "://" in url else url


class _Remote:
    """The registry's tree on an object store through fsspec (see the module doc for how versions are written)."""

    def __init__(self, url: str, fs: Any, base: str) -> None:
        self.url, self.fs, self.base = url.rstrip("/"), fs, base.rstrip("/")
        protocol = fs.protocol
        self.protocol = protocol if isinstance(protocol, str) else protocol[0]

    @classmethod
    def open(cls, url: str) -> _Remote:
        import fsspec

        try:
            fs, base = fsspec.core.url_to_fs(url)
        except (ImportError, ValueError) as exc:  # s3fs not installed, a malformed URL
            hint = " (install the s3 extra: pip install 'neckhead[s3]')" if url.startswith(("s3://", "s3a://")) else ""
            raise RegistryError(f"cannot open the registry at {url}: {exc}{hint}") from exc
        return cls(url, fs, str(base))

    @property
    def is_s3(self) -> bool:
        return self.protocol in ("s3", "s3a")

    def url_of(self, rel: str) -> str:
        return f"{self.url}/{rel}" if rel else self.url

    def _path(self, rel: str) -> str:
        return f"{self.base}/{rel}" if rel else self.base

    def _denied(self, exc: BaseException) -> RegistryError:
        hint = (
            ": check the credentials in the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_PROFILE)"
            if self.is_s3
            else ""
        )
        return RegistryError(f"the registry at {self.url}: access is denied{hint}: {exc}")

    def check(self) -> None:
        """On S3 a HeadBucket (the bucket exists, these credentials may use it); elsewhere a listing of the root."""
        try:
            if self.is_s3:
                bucket = self.base.split("/", 1)[0]
                try:
                    self.fs.call_s3("head_bucket", Bucket=bucket)
                except FileNotFoundError as exc:
                    raise RegistryError(
                        f"the registry at {self.url}: the S3 bucket {bucket!r} does not exist; create it first "
                        "(neckhead never creates buckets)"
                    ) from exc
            elif self.fs.exists(self.base) and not self.fs.isdir(self.base):
                raise RegistryError(f"the registry at {self.url} is not a directory")
        except RegistryError:
            raise
        except PermissionError as exc:
            raise self._denied(exc) from exc
        except Exception as exc:  # botocore's NoCredentialsError, EndpointConnectionError, ...: not OSErrors
            raise RegistryError(f"cannot reach the registry at {self.url}: {exc}") from exc

    def _call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        """One store call; a refused or failed one as a RegistryError that names the registry."""
        try:
            return fn(*args, **kwargs)
        except (FileNotFoundError, FileExistsError):
            raise
        except PermissionError as exc:
            raise self._denied(exc) from exc
        except OSError as exc:
            raise RegistryError(f"the registry at {self.url}: cannot {what}: {exc}") from exc

    def get(self, rel: str, *, missing_ok: bool = False) -> bytes | None:
        try:
            data: bytes = self._call(f"read {rel}", self.fs.cat_file, self._path(rel))
        except FileNotFoundError:
            if missing_ok:
                return None
            raise RegistryError(f"no {self.url_of(rel)}") from None
        return data

    def put(self, rel: str, data: bytes, *, create: bool = False) -> None:
        """One PUT; with `create`, FileExistsError when the object exists (S3: If-None-Match: *)."""
        path = self._path(rel)
        self._call(f"write {rel}", self.fs.pipe_file, path, data, mode="create" if create else "overwrite")
        self.fs.invalidate_cache(path)

    def _files(self, prefix: str) -> builtins.list[str]:
        """Every object under `prefix`, as paths relative to the registry's root (listings never cached)."""
        self.fs.invalidate_cache(self._path(prefix))
        try:
            found = self._call(f"list {prefix or '/'}", self.fs.find, self._path(prefix))
        except FileNotFoundError:
            return []
        start = len(self.base) + 1
        return [str(p)[start:] for p in found]

    def numbers(self, name: str, *, committed: bool) -> builtins.list[int]:
        """The version numbers of `name`: taken (any object under v<N>/) or committed (v<N>/model.json exists)."""
        out = set()
        for rel in self._files(name):
            parts = rel.split("/")
            match = _VERSION_RE.fullmatch(parts[1]) if len(parts) == 3 else None  # name/vN/file
            if match is not None and (not committed or parts[2] == CARD_FILE):
                out.add(int(match.group(1)))
        return sorted(out)

    def list(self) -> dict[str, builtins.list[int]]:
        out: dict[str, set[int]] = {}
        for rel in self._files(""):
            parts = rel.split("/")
            if len(parts) != 3 or parts[2] != CARD_FILE or NAME_RE.fullmatch(parts[0]) is None:
                continue
            match = _VERSION_RE.fullmatch(parts[1])
            if match is not None:
                out.setdefault(parts[0], set()).add(int(match.group(1)))
        return {name: sorted(numbers) for name, numbers in sorted(out.items())}

    def _model(self, name: str, version: int | None, onnx_url: str, card_url: str, *, verify: bool) -> ModelVersion:
        try:
            raw = self._call(f"read {card_url}", self.fs.cat_file, _strip(card_url))
        except FileNotFoundError:
            raise RegistryError(f"no {CARD_FILE} at {card_url}: a model is {ONNX_FILE} + {CARD_FILE}") from None
        try:
            card = card_from_json(raw)
        except ModelCardError as exc:
            raise RegistryError(f"{card_url}: {exc}") from exc
        mv = ModelVersion(
            card["name"] if version is None else name,
            version,
            Path(_strip(onnx_url)),
            Path(_strip(card_url)),
            card,
            onnx_url=onnx_url,
            fs=self.fs,
        )
        if verify:
            try:
                data = self._call(f"read {onnx_url}", mv.read_onnx)
            except FileNotFoundError:
                raise RegistryError(f"no {ONNX_FILE} at {onnx_url}: a model is {ONNX_FILE} + {CARD_FILE}") from None
            _check_digest(card, data, onnx_url)
        return mv

    def load(self, name: str, version: int, *, verify: bool) -> ModelVersion:
        where = self.url_of(f"{name}/v{version}")
        return self._model(name, version, f"{where}/{ONNX_FILE}", f"{where}/{CARD_FILE}", verify=verify)

    def load_url(self, url: str) -> ModelVersion:
        """A model outside the registry: a directory URL holding model.onnx + model.json, or a .onnx URL."""
        url = url.rstrip("/")
        if url.endswith(".onnx"):
            return self._model("", None, url, url.rsplit("/", 1)[0] + "/" + CARD_FILE, verify=True)
        return self._model("", None, f"{url}/{ONNX_FILE}", f"{url}/{CARD_FILE}", verify=True)

    def register(self, model_dir: Path, name: str) -> ModelVersion:
        """model.onnx then model.json into the first free v<N> (create-only PUTs); the upload read back and checked."""
        onnx, card_bytes = (model_dir / ONNX_FILE).read_bytes(), (model_dir / CARD_FILE).read_bytes()
        try:
            card = card_from_json(card_bytes)
            _check_digest(card, onnx, str(model_dir / ONNX_FILE))
        except (ModelCardError, RegistryError) as exc:
            raise RegistryError(
                f"cannot register {model_dir} as {name!r}: its files changed while they were read: {exc}"
            ) from exc
        self.check()
        for _ in range(_MAX_TRIES):
            numbers = self.numbers(name, committed=False)
            version = (numbers[-1] if numbers else 0) + 1
            try:
                self.put(f"{name}/v{version}/{ONNX_FILE}", onnx, create=True)
            except FileExistsError:
                continue  # another registration took v<N> first: take the next number
            self.put(f"{name}/v{version}/{CARD_FILE}", card_bytes, create=True)
            return self.load(name, version, verify=True)
        raise RegistryError(f"could not find a free version number for {name!r} under {self.url_of(name)}")


def _check_digest(card: ModelCard, data: bytes, where: str) -> None:
    expected, actual = card["onnx"]["sha256"], hashlib.sha256(data).hexdigest()
    if actual != expected:
        raise RegistryError(
            f"{where}: sha256 {actual} does not match the model card's {expected} "
            "(the file was modified, or the card belongs to another export)"
        )
