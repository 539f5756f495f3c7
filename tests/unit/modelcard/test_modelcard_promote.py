"""Registry promotions: a persisted pointer to the version to serve, written atomically, read back after a restart."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_modelcard_registry import make_model_dir, scale_of

from neckhead.modelcard import Registry, RegistryError
from neckhead.modelcard.registry import PROMOTED_FILE


@pytest.fixture
def registry(tmp_path: Path) -> Registry:
    reg = Registry(tmp_path / "registry")
    reg.register(make_model_dir(tmp_path / "a", scale=1.0), "tiny")
    reg.register(make_model_dir(tmp_path / "b", scale=2.0), "tiny")
    return reg


def test_nothing_promoted_serves_the_newest(registry: Registry) -> None:
    assert registry.promoted("tiny") is None
    assert registry.serving("tiny").version == 2
    assert registry.resolve("tiny", promoted=True).version == 2


def test_promote_is_persisted_and_read_by_a_new_registry_object(registry: Registry) -> None:
    promoted = registry.promote("tiny", 1)
    assert promoted.version == 1 and scale_of(promoted) == pytest.approx(1.0)
    again = Registry(registry.root)
    assert again.promoted("tiny") == 1 and again.serving("tiny").version == 1
    record = json.loads((registry.root / "tiny" / PROMOTED_FILE).read_text())
    assert record["name"] == "tiny" and record["version"] == 1 and record["promoted_utc"].endswith("Z")


def test_resolve_with_promoted_follows_the_pointer_but_latest_and_pins_do_not(registry: Registry) -> None:
    registry.promote("tiny", 1)
    assert registry.resolve("tiny", promoted=True).version == 1
    assert registry.resolve("tiny").version == 2  # the existing meaning of a bare name is unchanged
    assert registry.resolve("tiny:latest", promoted=True).version == 2
    assert registry.resolve("tiny@v2", promoted=True).version == 2


def test_promoting_an_unknown_version_or_name_fails_and_writes_nothing(registry: Registry) -> None:
    with pytest.raises(RegistryError, match="has no v3"):
        registry.promote("tiny", 3)
    with pytest.raises(RegistryError, match="no model named 'other'"):
        registry.promote("other", 1)
    assert not (registry.root / "tiny" / PROMOTED_FILE).exists()


def test_the_pointer_does_not_count_as_a_version(registry: Registry) -> None:
    registry.promote("tiny", 2)
    assert registry.list() == {"tiny": [1, 2]}
    assert [v.version for v in registry.versions("tiny")] == [1, 2]


def test_a_corrupt_or_dangling_pointer_is_an_error_not_a_silent_fallback(registry: Registry) -> None:
    pointer = registry.root / "tiny" / PROMOTED_FILE
    pointer.write_text("{not json")
    with pytest.raises(RegistryError, match="unreadable promotion record"):
        registry.serving("tiny")
    pointer.write_text(json.dumps({"name": "tiny", "version": 9}))
    with pytest.raises(RegistryError, match="promotes v9 of 'tiny', which does not exist"):
        registry.serving("tiny")
    pointer.write_text(json.dumps({"name": "other", "version": 1}))
    with pytest.raises(RegistryError, match="invalid promotion record"):
        registry.promoted("tiny")


def test_promote_leaves_no_temporary_files(registry: Registry) -> None:
    registry.promote("tiny", 1)
    registry.promote("tiny", 2)
    names = sorted(p.name for p in (registry.root / "tiny").iterdir())
    assert names == [PROMOTED_FILE, "v1", "v2"]
