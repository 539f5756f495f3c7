"""ONNX export of a trained network, checked against eager PyTorch before anything is written.

`export_onnx` exports a module mapping float32 (B, n_in) -> (B, n_out) with the torch.export-based ("dynamo")
exporter: CPU, eval mode, one named input and output, a dynamic batch dimension. It then runs the exported bytes
in ONNX Runtime (CPUExecutionProvider) on the caller's real inputs and on a batch of another size, compares with
PyTorch, and only when they agree within `atol` writes the file (atomically: a temporary file beside it, then a
rename), so a failed export never creates or replaces `path`.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import logging
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import torch

from neckhead.atomic import write_bytes_atomic
from neckhead.errors import NeckheadError

OPSET = 20
"""The ONNX opset of every export (torch 2.13's default; ONNX Runtime 1.31 runs it)."""

# The exporter logs one warning per torchvision op it skips when torchvision is absent (it is, here: not needed).
_NOISY_LOGGERS = ("torch.onnx._internal.exporter._registration",)


class ExportError(NeckheadError, RuntimeError):
    """The module could not be exported, or the ONNX graph does not compute what the module computes."""


def _as_inputs(example_inputs: np.ndarray) -> np.ndarray:
    x = np.asarray(example_inputs)
    if x.dtype != np.float32:
        raise ValueError(f"example_inputs must be float32, not {x.dtype}: the model's input contract is float32")
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"example_inputs must be (batch >= 1, n_in >= 1), not {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("example_inputs contain non-finite values")
    return np.ascontiguousarray(x)


def _other_batch(x: np.ndarray) -> np.ndarray:
    """Rows of `x` forming a batch of another size (3 rows, or 2 when `x` has 3), to prove the batch is dynamic."""
    n = 3 if x.shape[0] != 3 else 2
    return np.ascontiguousarray(x[np.arange(n) % x.shape[0]])


@contextmanager
def _cpu_eval(module: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """The module on CPU in eval mode: a CPU copy when any of it lives elsewhere, else itself (modes restored)."""
    tensors = itertools.chain(module.parameters(), module.buffers())
    if any(t.device.type != "cpu" for t in tensors):
        yield copy.deepcopy(module).cpu().eval()
        return
    modes = [(m, m.training) for m in module.modules()]
    module.eval()
    try:
        yield module
    finally:
        for m, training in modes:
            m.training = training


def _forward(module: torch.nn.Module, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        out = module(torch.from_numpy(x.copy()))
    if not isinstance(out, torch.Tensor):
        raise ExportError(f"the module returns {type(out).__name__}; export_onnx needs one (B, n_out) tensor")
    if out.dtype != torch.float32 or out.ndim != 2 or out.shape[0] != x.shape[0]:
        raise ExportError(
            f"the module maps {tuple(x.shape)} float32 to {tuple(out.shape)} {out.dtype}; "
            f"expected ({x.shape[0]}, n_out) float32"
        )
    result: np.ndarray = out.detach().cpu().numpy()
    return result


@contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporter's deprecation chatter from torch internals and its torchvision notices, locally."""
    loggers = [logging.getLogger(name) for name in _NOISY_LOGGERS]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        try:
            yield
        finally:
            for lg, level in zip(loggers, levels, strict=True):
                lg.setLevel(level)


def _export_bytes(module: torch.nn.Module, x: np.ndarray, input_name: str, output_name: str) -> bytes:
    # torch.export specialises a dimension of size 1, so trace with at least two rows.
    trace = x if x.shape[0] >= 2 else np.repeat(x, 2, axis=0)
    batch = torch.export.Dim("batch")
    try:
        with _quiet_exporter():
            program = torch.onnx.export(
                module,
                (torch.from_numpy(trace.copy()),),
                None,
                dynamo=True,
                opset_version=OPSET,
                input_names=[input_name],
                output_names=[output_name],
                dynamic_shapes=({0: batch},),
                optimize=True,
                verify=False,
                report=False,
                verbose=False,
                external_data=False,
            )
    except Exception as exc:
        raise ExportError(f"torch.onnx.export failed: {type(exc).__name__}: {exc}") from exc
    if program is None:
        raise ExportError("torch.onnx.export returned no program")
    data: bytes = program.model_proto.SerializeToString()
    return data


def _opset(data: bytes) -> int:
    model = onnx.load_model_from_string(data)
    for entry in model.opset_import:
        if entry.domain in ("", "ai.onnx"):
            return int(entry.version)
    raise ExportError("the exported model imports no default-domain ONNX opset")


def check_onnx_bytes(
    data: bytes, cases: list[tuple[np.ndarray, np.ndarray]], input_name: str, output_name: str, atol: float
) -> float:
    """Run `data` in ONNX Runtime (CPU) on each (input, expected output); the max abs difference, or ExportError.

    Also checks the graph's interface: one input `input_name` and one output `output_name`, batch dimension dynamic.
    """
    options = ort.SessionOptions()
    options.log_severity_level = 3
    try:
        session = ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])
    except Exception as exc:
        raise ExportError(f"ONNX Runtime cannot load the exported model: {exc}") from exc
    ins, outs = session.get_inputs(), session.get_outputs()
    if [i.name for i in ins] != [input_name] or [o.name for o in outs] != [output_name]:
        raise ExportError(
            f"the ONNX graph maps {[i.name for i in ins]} -> {[o.name for o in outs]}, expected "
            f"[{input_name!r}] -> [{output_name!r}]"
        )
    if isinstance(ins[0].shape[0], int) or isinstance(outs[0].shape[0], int):
        raise ExportError(f"the ONNX graph's batch dimension is fixed: {ins[0].shape} -> {outs[0].shape}")
    worst = 0.0
    for x, expected in cases:
        try:
            (got,) = session.run([output_name], {input_name: x})
        except Exception as exc:
            raise ExportError(f"ONNX Runtime failed on a batch of {x.shape[0]}: {exc}") from exc
        got = np.asarray(got)
        if got.shape != expected.shape:
            raise ExportError(f"ONNX Runtime gives {got.shape} on a batch of {x.shape[0]}, PyTorch {expected.shape}")
        diff = float(np.max(np.abs(got.astype(np.float64) - expected.astype(np.float64))))
        if not diff <= atol:  # also catches NaN
            raise ExportError(
                f"ONNX Runtime and PyTorch disagree on a batch of {x.shape[0]}: max abs difference "
                f"{diff:.3g} > atol {atol:g}"
            )
        worst = max(worst, diff)
    return worst


def export_onnx(
    module: torch.nn.Module,
    example_inputs: np.ndarray,
    path: Path,
    input_name: str = "input",
    output_name: str = "activations",
    atol: float = 1e-5,
) -> dict[str, Any]:
    """Export `module` ((B, n_in) float32 -> (B, n_out) float32) to ONNX at `path`, checked; a summary.

    `example_inputs` are real inputs (e.g. validation samples): they are traced, and ONNX Runtime's outputs on
    them and on a batch of another size must match PyTorch's within `atol`, else ExportError and `path` is left as
    it was. Returns {"opset", "bytes", "sha256", "max_abs_diff", "checked_rows", "input_name", "output_name",
    "n_inputs", "n_outputs"} (what `neckhead.modelcard.build_card` takes as `onnx`).
    """
    if not isinstance(module, torch.nn.Module):
        raise TypeError(f"module must be a torch.nn.Module, not {type(module).__name__}")
    if not input_name or not output_name or input_name == output_name:
        raise ValueError(f"input and output names must be distinct and non-empty: {input_name!r}, {output_name!r}")
    if not atol >= 0:
        raise ValueError(f"atol must be >= 0, not {atol}")
    x = _as_inputs(example_inputs)
    x_other = _other_batch(x)
    with _cpu_eval(module) as work:
        expected, expected_other = _forward(work, x), _forward(work, x_other)
        data = _export_bytes(work, x, input_name, output_name)
    max_abs_diff = check_onnx_bytes(data, [(x, expected), (x_other, expected_other)], input_name, output_name, atol)
    summary: dict[str, Any] = {
        "opset": _opset(data),
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "max_abs_diff": max_abs_diff,
        "checked_rows": int(x.shape[0] + x_other.shape[0]),
        "input_name": input_name,
        "output_name": output_name,
        "n_inputs": int(x.shape[1]),
        "n_outputs": int(expected.shape[1]),
    }
    write_bytes_atomic(Path(path), data, make_parents=True)
    return summary
