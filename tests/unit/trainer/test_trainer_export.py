"""ONNX export: a sigmoid MLP exports with a dynamic batch and named I/O, checked against PyTorch before writing."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import pytest
import torch

from neckhead.trainer.export import OPSET, ExportError, export_onnx

LAYERS = [74, 400, 300, 200, 72]


def sigmoid_mlp(layers: list[int]) -> torch.nn.Sequential:
    torch.manual_seed(0)
    modules: list[torch.nn.Module] = []
    for n_in, n_out in itertools.pairwise(layers):
        modules += [torch.nn.Linear(n_in, n_out), torch.nn.Sigmoid()]
    return torch.nn.Sequential(*modules)


class DiffersWhenExported(torch.nn.Module):
    """Eager: a sigmoid layer. While being exported: a different function, so the exported graph is wrong."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = torch.nn.Linear(74, 72)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(self.linear(x))
        if torch.onnx.is_in_onnx_export():
            return 1.0 - y
        return y


def inputs(rows: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (rows, LAYERS[0])).astype(np.float32)


def session(path: Path) -> ort.InferenceSession:
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


def eager(module: torch.nn.Module, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        result: np.ndarray = module(torch.from_numpy(x)).numpy()
    return result


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One export of the 74-400-300-200-72 sigmoid MLP (left in training mode by its caller), shared by the tests."""
    module = sigmoid_mlp(LAYERS)
    assert module.training
    x = inputs(20, seed=1)
    path = tmp_path_factory.mktemp("export") / "model.onnx"
    summary = export_onnx(module, x, path)
    return {"module": module, "x": x, "path": path, "summary": summary, "training_after": module.training}


def test_exported_mlp_agrees_with_torch_on_the_example_inputs(exported: dict[str, Any]) -> None:
    x = exported["x"]
    (got,) = session(exported["path"]).run(None, {"input": x})
    module = exported["module"].eval()
    np.testing.assert_allclose(got, eager(module, x), rtol=0, atol=1e-5)
    assert exported["summary"]["max_abs_diff"] <= 1e-5


@pytest.mark.parametrize("batch", [1, 50])
def test_exported_file_runs_at_other_batch_sizes_with_named_input_and_output(
    exported: dict[str, Any], batch: int
) -> None:
    sess = session(exported["path"])
    assert [i.name for i in sess.get_inputs()] == ["input"]
    assert [o.name for o in sess.get_outputs()] == ["activations"]
    assert not isinstance(sess.get_inputs()[0].shape[0], int)  # symbolic batch dimension
    assert sess.get_inputs()[0].shape[1:] == [74] and sess.get_outputs()[0].shape[1:] == [72]
    x = inputs(batch, seed=100 + batch)
    (got,) = sess.run(["activations"], {"input": x})
    assert got.shape == (batch, 72) and got.dtype == np.float32
    np.testing.assert_allclose(got, eager(exported["module"].eval(), x), rtol=0, atol=1e-5)


def test_returned_sha256_and_size_are_those_of_the_written_file(exported: dict[str, Any]) -> None:
    data = exported["path"].read_bytes()
    assert exported["summary"]["sha256"] == hashlib.sha256(data).hexdigest()
    assert exported["summary"]["bytes"] == len(data)


def test_summary_describes_the_interface(exported: dict[str, Any]) -> None:
    summary = exported["summary"]
    assert set(summary) == {
        "opset",
        "bytes",
        "sha256",
        "max_abs_diff",
        "checked_rows",
        "input_name",
        "output_name",
        "n_inputs",
        "n_outputs",
    }
    assert summary["opset"] == OPSET
    assert (summary["input_name"], summary["output_name"]) == ("input", "activations")
    assert (summary["n_inputs"], summary["n_outputs"]) == (74, 72)
    assert summary["checked_rows"] == 20 + 3  # the example inputs, then a batch of another size


def test_export_leaves_the_callers_module_in_its_training_mode(exported: dict[str, Any]) -> None:
    assert exported["training_after"] is True


def test_export_writes_nothing_but_the_file(exported: dict[str, Any]) -> None:
    assert [p.name for p in exported["path"].parent.iterdir()] == ["model.onnx"]


def test_an_export_that_differs_from_eager_raises_and_keeps_the_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "model.onnx"
    path.write_bytes(b"the previous, good model")
    with pytest.raises(ExportError, match=r"max abs difference \d"):
        export_onnx(DiffersWhenExported(), inputs(8, seed=2), path)
    assert path.read_bytes() == b"the previous, good model"
    assert [p.name for p in tmp_path.iterdir()] == ["model.onnx"]  # no temporary file left behind


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((4, 74), np.float64),
        np.zeros(74, np.float32),
        np.zeros((0, 74), np.float32),
        np.full((4, 74), np.nan, np.float32),
    ],
)
def test_export_refuses_inputs_outside_the_float32_batch_contract(tmp_path: Path, bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="example_inputs"):
        export_onnx(sigmoid_mlp([74, 72]), bad, tmp_path / "model.onnx")
    assert list(tmp_path.iterdir()) == []
