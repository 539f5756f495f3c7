"""The model registry on an fsspec URL (memory:// here; s3:// against a real S3 server in
tests/integration/storage/test_s3.py): the same versions, references and refusals as on a local directory."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import fsspec
import pytest
from test_modelcard_registry import make_model_dir

from neckhead.modelcard import CARD_FILE, ONNX_FILE, Registry, RegistryError
from neckhead.modelcard.registry import is_url


@pytest.fixture
def url() -> Iterator[str]:
    root = f"memory://registry-{uuid.uuid4().hex[:8]}"
    yield root
    fs = fsspec.filesystem("memory")
    if fs.exists(root):
        fs.rm(root, recursive=True)


def test_versions_on_a_url_are_numbered_and_read_back(url: str, tmp_path: Path) -> None:
    reg = Registry(url)
    first = reg.register(make_model_dir(tmp_path / "a"), "sda")
    second = reg.register(make_model_dir(tmp_path / "b", scale=2.0), "sda")
    assert (first.version, second.version) == (1, 2)
    assert reg.list() == {"sda": [1, 2]}
    assert second.onnx_url == f"{url}/sda/v2/{ONNX_FILE}" and second.is_remote
    assert reg.latest("sda").read_onnx() == (tmp_path / "b" / ONNX_FILE).read_bytes()
    assert [v.version for v in reg.versions("sda")] == [1, 2]


def test_references_resolve_on_a_url(url: str, tmp_path: Path) -> None:
    reg = Registry(url)
    reg.register(make_model_dir(tmp_path / "a"), "sda")
    reg.register(make_model_dir(tmp_path / "b", scale=2.0), "sda")
    assert reg.resolve("sda").version == 2
    assert reg.resolve("sda@v1").version == 1
    reg.promote("sda", 1)
    assert reg.promoted("sda") == 1
    assert reg.resolve("sda", promoted=True).version == 1 and reg.resolve("sda:latest", promoted=True).version == 2
    outside = reg.resolve(f"{url}/sda/v2")  # a directory URL: a model outside the registry
    assert outside.version is None and outside.read_onnx() == reg.version("sda", 2).read_onnx()


def test_a_half_written_version_is_invisible_and_never_overwritten(url: str, tmp_path: Path) -> None:
    """A registration that died after its model.onnx: no version v1 to readers, and the next one takes v2."""
    fs = fsspec.filesystem("memory")
    fs.pipe_file(f"{url}/sda/v1/{ONNX_FILE}", b"half")
    reg = Registry(url)
    assert reg.list() == {}
    version = reg.register(make_model_dir(tmp_path / "a"), "sda")
    assert version.version == 2 and fs.cat_file(f"{url}/sda/v1/{ONNX_FILE}") == b"half"
    assert reg.list() == {"sda": [2]}


def test_a_tampered_network_on_a_url_is_refused(url: str, tmp_path: Path) -> None:
    reg = Registry(url)
    reg.register(make_model_dir(tmp_path / "a"), "sda")
    fsspec.filesystem("memory").pipe_file(f"{url}/sda/v1/{ONNX_FILE}", b"not the network")
    with pytest.raises(RegistryError, match="sha256"):
        reg.latest("sda")


def test_unknown_names_on_a_url_say_what_the_registry_holds(url: str, tmp_path: Path) -> None:
    reg = Registry(url)
    with pytest.raises(RegistryError, match="the registry is empty"):
        reg.latest("sda")
    reg.register(make_model_dir(tmp_path / "a"), "sda")
    with pytest.raises(RegistryError, match=r"known: sda"):
        reg.latest("other")


def test_a_registry_on_a_url_has_no_local_root(url: str) -> None:
    reg = Registry(url)
    assert reg.is_remote and reg.url == url
    with pytest.raises(RegistryError, match="object store"):
        _ = reg.root
    reg.check()  # an empty memory store is usable


def test_local_locations_stay_local(tmp_path: Path) -> None:
    assert not is_url(str(tmp_path)) and not is_url(tmp_path) and not is_url(f"file://{tmp_path}")
    assert is_url("s3://bucket/models") and is_url("memory://x")
    reg = Registry(str(tmp_path / "registry"))
    assert not reg.is_remote and reg.root == tmp_path / "registry"
    version = reg.register(make_model_dir(tmp_path / "a"), "sda")
    assert version.onnx_path == tmp_path / "registry" / "sda" / "v1" / ONNX_FILE
    assert version.card_path.name == CARD_FILE and not version.is_remote
    assert version.read_onnx() == version.onnx_path.read_bytes()
