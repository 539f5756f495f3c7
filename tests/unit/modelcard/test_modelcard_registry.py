"""The model registry: numbered immutable versions, every reference form, and its refusals."""

from __future__ import annotations

import hashlib
import threading
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper

from neckhead.modelcard import CARD_FILE, ONNX_FILE, ModelVersion, Registry, RegistryError, build_card, write_card

N_IN, N_OUT = 6, 4


def make_model_dir(directory: Path, scale: float = 1.0, name: str = "tiny") -> Path:
    """A real model directory: an ONNX network computing sigmoid(scale * x[:, :N_OUT]) and its valid card."""
    graph = helper.make_graph(
        [
            helper.make_node("Slice", ["input", "starts", "ends", "axes"], ["sliced"]),
            helper.make_node("Mul", ["sliced", "scale"], ["scaled"]),
            helper.make_node("Sigmoid", ["scaled"], ["activations"]),
        ],
        "tiny",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["batch", N_IN])],
        [helper.make_tensor_value_info("activations", TensorProto.FLOAT, ["batch", N_OUT])],
        initializer=[
            helper.make_tensor("starts", TensorProto.INT64, [1], [0]),
            helper.make_tensor("ends", TensorProto.INT64, [1], [N_OUT]),
            helper.make_tensor("axes", TensorProto.INT64, [1], [1]),
            helper.make_tensor("scale", TensorProto.FLOAT, [], [scale]),
        ],
    )
    data = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 20)], ir_version=10).SerializeToString()
    directory.mkdir(parents=True, exist_ok=True)
    (directory / ONNX_FILE).write_bytes(data)
    card = build_card(
        name=name,
        arch="mlp",
        preset="fast",
        anatomy_hash=hashlib.sha256(b"anatomy").hexdigest(),
        dataset={"id": "ds-1", "url": "file:///data/tiny", "grid": "tiny", "n_samples": 10},
        inputs=[
            {
                "name": "input",
                "shape": [None, N_IN],
                "dtype": "float32",
                "units": "mixed",
                "columns": [f"x{i}" for i in range(N_IN)],
            }
        ],
        outputs=[
            {
                "name": "activations",
                "shape": [None, N_OUT],
                "dtype": "float32",
                "units": "activation (0..1)",
                "columns": [f"m{i}" for i in range(N_OUT)],
            }
        ],
        metrics={"val_mse": 0.01},
        training={"config": {"scale": scale}, "wall_s": 1.0, "device": "cpu", "epochs": 1},
        onnx={
            "sha256": hashlib.sha256(data).hexdigest(),
            "bytes": len(data),
            "opset": 20,
            "input_name": "input",
            "output_name": "activations",
            "n_inputs": N_IN,
            "n_outputs": N_OUT,
        },
        created_utc="2026-01-02T03:04:05Z",
    )
    write_card(card, directory / CARD_FILE)
    return directory


def scale_of(version: ModelVersion) -> float:
    """Run the registered network: which of the source models it is (by its scale)."""
    session = ort.InferenceSession(str(version.onnx_path), providers=["CPUExecutionProvider"])
    x = np.ones((1, N_IN), np.float32)
    (y,) = session.run(["activations"], {"input": x})
    return float(np.log(y[0, 0] / (1.0 - y[0, 0])))


@pytest.fixture
def registry(tmp_path: Path) -> Registry:
    return Registry(tmp_path / "registry")


@pytest.fixture
def model_a(tmp_path: Path) -> Path:
    return make_model_dir(tmp_path / "runs" / "a", scale=1.0)


@pytest.fixture
def model_b(tmp_path: Path) -> Path:
    return make_model_dir(tmp_path / "runs" / "b", scale=2.0)


def test_register_copies_the_model_into_v1_of_its_name(registry: Registry, model_a: Path) -> None:
    version = registry.register(model_a, "sda-paper")
    assert (version.name, version.version) == ("sda-paper", 1)
    assert version.onnx_path == registry.root / "sda-paper" / "v1" / ONNX_FILE
    assert version.card_path == registry.root / "sda-paper" / "v1" / CARD_FILE
    assert version.onnx_path.read_bytes() == (model_a / ONNX_FILE).read_bytes()
    assert version.card_path.read_bytes() == (model_a / CARD_FILE).read_bytes()
    assert version.card["onnx"]["sha256"] == hashlib.sha256(version.onnx_path.read_bytes()).hexdigest()
    assert version.ref == "sda-paper@v1"


def test_versions_increment_per_name(registry: Registry, model_a: Path, model_b: Path) -> None:
    assert registry.register(model_a, "sda").version == 1
    assert registry.register(model_b, "sda").version == 2
    assert registry.register(model_b, "mlp").version == 1
    assert [v.version for v in registry.versions("sda")] == [1, 2]
    assert registry.list() == {"mlp": [1], "sda": [1, 2]}


def test_registering_again_never_overwrites_an_existing_version(
    registry: Registry, model_a: Path, model_b: Path
) -> None:
    first = registry.register(model_a, "sda")
    before = first.onnx_path.read_bytes(), first.card_path.read_bytes()
    registry.register(model_b, "sda")
    assert (first.onnx_path.read_bytes(), first.card_path.read_bytes()) == before
    assert scale_of(registry.resolve("sda@v1")) == pytest.approx(1.0, abs=1e-5)
    assert scale_of(registry.resolve("sda@v2")) == pytest.approx(2.0, abs=1e-5)


def test_a_version_number_already_taken_on_disk_is_skipped_not_replaced(registry: Registry, model_a: Path) -> None:
    squatter = registry.root / "sda" / "v1"
    squatter.mkdir(parents=True)
    (squatter / "keep.txt").write_text("not mine")
    version = registry.register(model_a, "sda")
    assert version.version == 2
    assert (squatter / "keep.txt").read_text() == "not mine"


def test_two_registrations_at_once_get_v1_and_v2(registry: Registry, model_a: Path, model_b: Path) -> None:
    start = threading.Barrier(2)
    results: dict[str, ModelVersion] = {}
    errors: list[BaseException] = []

    def register(source: Path, key: str) -> None:
        try:
            start.wait()
            results[key] = registry.register(source, "sda")
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=register, args=(src, key)) for src, key in ((model_a, "a"), (model_b, "b"))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert errors == []
    assert {v.version for v in results.values()} == {1, 2}
    for key, expected_scale in (("a", 1.0), ("b", 2.0)):
        assert scale_of(registry.resolve(results[key].ref)) == pytest.approx(expected_scale, abs=1e-5)
    assert sorted(p.name for p in (registry.root / "sda").iterdir()) == ["v1", "v2"]  # no temporary dirs left


def test_latest_is_the_highest_version(registry: Registry, model_a: Path, model_b: Path) -> None:
    registry.register(model_a, "sda")
    registry.register(model_b, "sda")
    latest = registry.latest("sda")
    assert latest.version == 2
    assert scale_of(latest) == pytest.approx(2.0, abs=1e-5)


@pytest.mark.parametrize(("ref", "expected"), [("sda", 2), ("sda:latest", 2), ("sda@v1", 1), ("sda@v2", 2)])
def test_resolve_registry_references(registry: Registry, model_a: Path, model_b: Path, ref: str, expected: int) -> None:
    registry.register(model_a, "sda")
    registry.register(model_b, "sda")
    version = registry.resolve(ref)
    assert (version.name, version.version) == ("sda", expected)
    assert version.onnx_path == registry.root / "sda" / f"v{expected}" / ONNX_FILE


def test_resolve_a_model_directory_path(registry: Registry, model_a: Path) -> None:
    for ref in (model_a, str(model_a)):
        version = registry.resolve(ref)
        assert (version.name, version.version) == ("tiny", None)
        assert version.onnx_path == model_a / ONNX_FILE and version.card_path == model_a / CARD_FILE
        assert version.ref == str(model_a)


def test_resolve_a_path_to_model_onnx_finds_its_card_beside_it(registry: Registry, model_a: Path) -> None:
    version = registry.resolve(str(model_a / ONNX_FILE))
    assert version.card_path == model_a / CARD_FILE
    assert version.card["name"] == "tiny"


def test_resolve_a_renamed_onnx_file_uses_the_model_json_beside_it(registry: Registry, model_a: Path) -> None:
    renamed = model_a / "controller.onnx"
    (model_a / ONNX_FILE).rename(renamed)
    version = registry.resolve(str(renamed))
    assert version.onnx_path == renamed and version.card_path == model_a / CARD_FILE


def test_resolve_a_relative_directory_path(registry: Registry, model_a: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(model_a.parent)
    version = registry.resolve("./a")
    assert version.card_path == Path("a") / CARD_FILE


def test_resolve_a_path_into_the_registry_reports_its_name_and_version(registry: Registry, model_a: Path) -> None:
    registry.register(model_a, "sda")
    version = registry.resolve(str(registry.root / "sda" / "v1"))
    assert (version.name, version.version) == ("sda", 1)


def test_resolve_a_directory_without_model_json_fails(registry: Registry, model_a: Path) -> None:
    (model_a / CARD_FILE).unlink()
    with pytest.raises(RegistryError, match=r"no model\.json"):
        registry.resolve(str(model_a))
    with pytest.raises(RegistryError, match=r"no model\.json beside"):
        registry.resolve(str(model_a / ONNX_FILE))


def test_resolve_a_missing_path_fails(registry: Registry, tmp_path: Path) -> None:
    with pytest.raises(RegistryError, match="no such model directory or file"):
        registry.resolve(str(tmp_path / "nowhere"))


def test_unknown_name_lists_the_known_names(registry: Registry, model_a: Path) -> None:
    registry.register(model_a, "sda")
    registry.register(model_a, "mlp")
    with pytest.raises(RegistryError, match=r"no model named 'shallow' .*known: mlp, sda"):
        registry.resolve("shallow")
    with pytest.raises(RegistryError, match="no model named 'shallow'"):
        registry.versions("shallow")


def test_unknown_name_in_an_empty_registry_says_it_is_empty(registry: Registry) -> None:
    with pytest.raises(RegistryError, match="the registry is empty"):
        registry.latest("sda")
    assert registry.list() == {}


def test_unknown_version_lists_the_versions(registry: Registry, model_a: Path) -> None:
    registry.register(model_a, "sda")
    registry.register(model_a, "sda")
    with pytest.raises(RegistryError, match=r"'sda' has no v3 \(versions: v1, v2\)"):
        registry.resolve("sda@v3")


@pytest.mark.parametrize("ref", ["sda@3", "sda@v0", "sda:newest", "sda@v1:latest"])
def test_malformed_references_are_refused(registry: Registry, model_a: Path, ref: str) -> None:
    registry.register(model_a, "sda")
    with pytest.raises(RegistryError, match="invalid model"):
        registry.resolve(ref)


@pytest.mark.parametrize("name", ["", "SDA", "-sda", ".hidden", "_x", "a b", "a@b", "a:b", "a" * 65, "ünï"])
def test_register_refuses_invalid_names(registry: Registry, model_a: Path, name: str) -> None:
    with pytest.raises(RegistryError, match="invalid model name"):
        registry.register(model_a, name)
    assert not registry.root.exists() or list(registry.root.iterdir()) == []


@pytest.mark.parametrize("name", ["a", "0", "sda-paper_v2.1", "a" * 64])
def test_register_accepts_valid_names(registry: Registry, model_a: Path, name: str) -> None:
    assert registry.register(model_a, name).version == 1


def test_register_refuses_an_onnx_file_that_does_not_match_its_card(registry: Registry, model_a: Path) -> None:
    data = bytearray((model_a / ONNX_FILE).read_bytes())
    data[-1] ^= 0x01
    (model_a / ONNX_FILE).write_bytes(bytes(data))
    with pytest.raises(RegistryError, match="does not match the model card"):
        registry.register(model_a, "sda")
    assert not (registry.root / "sda").exists()  # neither a version nor a temporary directory


def test_register_refuses_an_invalid_card(registry: Registry, model_a: Path) -> None:
    card_path = model_a / CARD_FILE
    card_path.write_text(card_path.read_text().replace('"arch": "mlp"', '"arch": "transformer"'))
    with pytest.raises(RegistryError, match=r"\$\.arch"):
        registry.register(model_a, "sda")
    assert not (registry.root / "sda").exists()


def test_register_refuses_a_directory_without_model_json(registry: Registry, model_a: Path) -> None:
    (model_a / CARD_FILE).unlink()
    with pytest.raises(RegistryError, match=r"no model\.json in"):
        registry.register(model_a, "sda")


def test_resolve_detects_a_registered_onnx_file_modified_afterwards(registry: Registry, model_a: Path) -> None:
    version = registry.register(model_a, "sda")
    version.onnx_path.chmod(0o644)
    with version.onnx_path.open("ab") as fh:
        fh.write(b"\0")
    with pytest.raises(RegistryError, match="does not match the model card"):
        registry.resolve("sda")


def test_list_ignores_interrupted_registrations_and_stray_entries(registry: Registry, model_a: Path) -> None:
    registry.register(model_a, "sda")
    (registry.root / "sda" / ".incoming-deadbeef").mkdir()
    (registry.root / "sda" / "notes.txt").write_text("x")
    (registry.root / "Not-A-Name").mkdir()
    (registry.root / "empty").mkdir()
    assert registry.list() == {"sda": [1]}
    assert [v.version for v in registry.versions("sda")] == [1]


def test_registered_files_are_read_only(registry: Registry, model_a: Path) -> None:
    version = registry.register(model_a, "sda")
    assert version.onnx_path.stat().st_mode & 0o222 == 0
    assert version.card_path.stat().st_mode & 0o222 == 0


def test_model_version_is_frozen(registry: Registry, model_a: Path) -> None:
    version: Any = registry.register(model_a, "sda")
    with pytest.raises(AttributeError):
        version.version = 5
