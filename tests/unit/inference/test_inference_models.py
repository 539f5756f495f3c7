"""ModelManager: verified loading, interface checks against the card, several models, versions, atomic promotion."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from inference_fixtures import DEEP, SHALLOW, ModelSet, copy_registry, ort_run, raw_inputs

from neckhead.inference.models import ModelLoadError, ModelManager, OrtOptions, UnknownModelError
from neckhead.modelcard.card import read_card, sha256_file, write_card
from neckhead.modelcard.registry import Registry


def manager_for(registry: Path, **kw: object) -> ModelManager:
    return ModelManager(Registry(registry), OrtOptions(), warmup_iterations=2, **kw)  # type: ignore[arg-type]


def test_load_all_serves_several_models_side_by_side(models: ModelSet) -> None:
    manager = manager_for(models.registry)
    manager.load_all([DEEP, SHALLOW])
    assert manager.ready and manager.names == [DEEP, SHALLOW] and manager.default_name == DEEP
    deep, shallow = manager.get(DEEP), manager.get(SHALLOW)
    assert (deep.version, deep.n_in, shallow.version, shallow.n_in) == (2, 74, 1, 3)
    x = raw_inputs(3, 4)
    assert np.array_equal(shallow.run(x), ort_run(shallow.onnx_path, x))
    assert deep.oip_inputs == [{"name": "input", "datatype": "FP32", "shape": [-1, 74]}]


def test_a_model_loaded_from_a_path_has_no_version(models: ModelSet) -> None:
    manager = manager_for(models.registry)
    manager.load_all([str(models.runs["shallow-v1"] / "model.onnx")])
    model = manager.get()
    assert model.version is None and model.oip_version == "0" and manager.get(model.name, "0") is model


def test_an_onnx_file_that_disagrees_with_its_card_is_refused(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    onnx = registry / SHALLOW / "v1" / "model.onnx"
    onnx.chmod(0o644)
    onnx.write_bytes(onnx.read_bytes() + b"\x00")
    with pytest.raises(ModelLoadError, match="sha256"):
        manager_for(registry).load_all([SHALLOW])


def test_the_bytes_loaded_are_the_bytes_hashed(models: ModelSet, tmp_path: Path) -> None:
    """The file changing between the registry's check and the load is caught on the bytes actually loaded."""
    registry = copy_registry(models, tmp_path / "registry")
    manager = manager_for(registry)
    mv = manager.resolve(SHALLOW)
    mv.onnx_path.chmod(0o644)
    mv.onnx_path.write_bytes(mv.onnx_path.read_bytes()[:-4] + b"abcd")
    with pytest.raises(ModelLoadError, match="does not match its model card"):
        manager.load(mv, SHALLOW)


def test_a_card_whose_width_disagrees_with_the_graph_is_refused(models: ModelSet, tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.onnx").write_bytes((models.runs["shallow-v1"] / "model.onnx").read_bytes())
    card = read_card(models.runs["shallow-v1"] / "model.json")
    card["inputs"][0]["shape"] = [None, 4]
    card["inputs"][0]["columns"] = [*card["inputs"][0]["columns"], "extra"]
    card["onnx"]["n_inputs"] = 4
    write_card(card, run / "model.json")
    assert sha256_file(run / "model.onnx") == card["onnx"]["sha256"]
    with pytest.raises(ModelLoadError, match=r"has shape \['batch', 3\]; the card says \[batch, 4\]"):
        manager_for(models.registry).load_all([str(run)])


def test_unknown_references_and_duplicate_names_are_refused(models: ModelSet) -> None:
    manager = manager_for(models.registry)
    with pytest.raises(ModelLoadError, match="no model named 'nope'"):
        manager.resolve_all(["nope"])
    with pytest.raises(ModelLoadError, match="has no v7"):
        manager.resolve_all([f"{DEEP}@v7"])
    with pytest.raises(ModelLoadError, match="given twice"):
        manager.resolve_all([f"{DEEP}@v1", DEEP])


def test_get_unknown_name_or_version_lists_what_is_served(models: ModelSet) -> None:
    manager = manager_for(models.registry)
    manager.load_all([DEEP])
    with pytest.raises(UnknownModelError, match=r"served: sda-tiny"):
        manager.get("other")
    with pytest.raises(UnknownModelError, match=r"no loaded version '1' \(loaded: 2; serving 2\)"):
        manager.get(DEEP, "1")
    with pytest.raises(UnknownModelError):
        manager.get(DEEP, "v2")


def test_a_bare_name_serves_the_promoted_version_and_name_latest_the_newest(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    Registry(registry).promote(DEEP, 1)
    assert manager_for(registry).resolve(DEEP).version == 1
    assert manager_for(registry).resolve(f"{DEEP}:latest").version == 2


def test_promote_loads_warms_persists_then_swaps(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    manager = manager_for(registry)
    manager.load_all([f"{DEEP}@v1"])
    old = manager.get(DEEP)
    new, previous = manager.promote(DEEP, 2)
    assert previous is old and manager.get(DEEP) is new and new.version == 2
    assert json.loads((registry / DEEP / "promoted.json").read_text())["version"] == 2
    assert manager.get(DEEP, 1) is old  # kept loaded for clients pinned to it
    assert manager_for(registry).resolve(DEEP).version == 2  # a restart serves the promotion
    x = raw_inputs(74, 2)
    assert np.array_equal(new.run(x), ort_run(Registry(registry).version(DEEP, 2).onnx_path, x))
    back, _ = manager.promote(DEEP, 1)
    assert back is old  # a rollback reuses the loaded session


def test_only_max_loaded_versions_stay_loaded(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    manager = manager_for(registry, max_loaded_versions=1)
    manager.load_all([f"{DEEP}@v1"])
    manager.promote(DEEP, 2)
    assert [m.version for m in manager.loaded_versions(DEEP)] == [2]


def test_a_failed_promotion_changes_nothing(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    manager = manager_for(registry)
    manager.load_all([f"{DEEP}@v1"])
    onnx = registry / DEEP / "v2" / "model.onnx"
    onnx.chmod(0o644)
    onnx.write_bytes(onnx.read_bytes() + b"\x00")
    with pytest.raises(ModelLoadError, match="sha256"):
        manager.promote(DEEP, 2)
    with pytest.raises(UnknownModelError, match=r"has no v5 in the registry .* \(versions: v1, v2\)"):
        manager.promote(DEEP, 5)
    assert manager.get(DEEP).version == 1 and not (registry / DEEP / "promoted.json").exists()


def test_requests_racing_a_promotion_always_see_a_whole_model(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    manager = manager_for(registry)
    manager.load_all([f"{DEEP}@v1"])
    x = raw_inputs(74, 1, seed=3)
    answers = {v: ort_run(Registry(registry).version(DEEP, v).onnx_path, x) for v in (1, 2)}
    seen: list[tuple[int, bool]] = []
    stop = threading.Event()

    def reader() -> None:
        while not stop.is_set():
            model = manager.get(DEEP)
            assert model.version is not None
            seen.append((model.version, bool(np.array_equal(model.run(x), answers[model.version]))))

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        manager.promote(DEEP, 2)
        manager.promote(DEEP, 1)
        manager.promote(DEEP, 2)
    finally:
        stop.set()
        thread.join()
    assert seen and all(ok for _, ok in seen)
    assert {v for v, _ in seen} <= {1, 2}
