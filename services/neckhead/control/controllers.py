"""Voluntary controllers for the closed loop: a trainer's ONNX model in-process, or the same model behind the API.

Both build the network's input row from the loop's `Observation` exactly as the training pairs were built
(`neckhead.data.pairs`): the paper's inputs (θe, φe, 72 activations) for sda/mlp, proprioception and the sensed
effective gravity g − a in the base frame (the base accelerometer, in g: `Observation.gravity_base`) for `state`,
the target head direction for the 2006 `shallow` baseline (which has no idea of the shoulder tilt: it gets the
desired direction relative to level shoulders, and its reflex setpoint is level too, `preferred_setpoint`).
A network trained on a tone axis takes the loop's muscle tone as its last input (`TONE_COLUMN`, 75 inputs for
the SdA); one without it keeps today's inputs (74), and the card's input columns say which.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from neckhead.biomech.model import NeckModel
from neckhead.data.pairs import TONE_COLUMN, input_columns
from neckhead.errors import NeckheadError
from neckhead.modelcard.card import ModelCard, ModelCardError, read_card, verify_onnx
from neckhead.simulation.loop import Observation, OracleController, ReflexOnlyController, Setpoint, VoluntaryController
from neckhead.trainer.config import PAIR_INPUTS  # torch-free: the trainer's config module imports no torch


class ControllerError(NeckheadError, ValueError):
    """A controller that cannot drive this model: unknown spec, missing files, or a card for another anatomy."""


def input_row(arch: str, obs: Observation, tone: bool = False) -> np.ndarray:
    """The network input (1, n_in) float32 for an observation, in the column order of `input_columns`; `tone`:
    the observation's muscle tone as the last column (a network trained on a tone axis)."""
    variant = PAIR_INPUTS[arch]
    if variant == "activations":
        row = np.concatenate([obs.ego_error_rad, obs.activations])
    elif variant == "state":
        row = np.concatenate([obs.ego_error_rad, [obs.head_yaw_rad, obs.head_pitch_rad], obs.gravity_base])
    else:
        row = obs.desired_forward_world
    if tone:
        row = np.concatenate([row, [obs.tone]])
    return np.asarray(row, dtype=np.float32).reshape(1, -1)


def takes_tone(facts: NetworkFacts) -> bool:
    """Whether the network was trained on a tone axis (its last input column is the tone)."""
    return bool(facts.input_columns) and facts.input_columns[-1] == TONE_COLUMN


@dataclass(frozen=True)
class NetworkFacts:
    """What a controller needs to know about a network: from its model card, or from the API's model listing."""

    name: str
    arch: str
    anatomy_hash: str
    input_columns: tuple[str, ...]
    output_columns: tuple[str, ...]
    onnx_sha256: str
    dataset_id: str
    aggregation_rounds: int

    @classmethod
    def from_card(cls, card: ModelCard) -> NetworkFacts:
        return cls(
            name=card["name"],
            arch=card["arch"],
            anatomy_hash=card["anatomy_hash"],
            input_columns=tuple(card["inputs"][0]["columns"]),
            output_columns=tuple(card["outputs"][0]["columns"]),
            onnx_sha256=card["onnx"]["sha256"],
            dataset_id=card["dataset"]["id"],
            aggregation_rounds=len(card["training"].get("aggregation", [])),
        )


def check_card_fits(card: ModelCard | NetworkFacts, model: NeckModel, source: str) -> None:
    """Refuse a model card whose anatomy, muscle order or input columns do not belong to `model`."""
    facts = card if isinstance(card, NetworkFacts) else NetworkFacts.from_card(card)
    if facts.anatomy_hash != model.anatomy_hash:
        raise ControllerError(
            f"{source}: model card anatomy_hash {facts.anatomy_hash[:12]}... does not match "
            f"the simulated model {model.name!r} ({model.anatomy_hash[:12]}...): the network was "
            "trained on another anatomy"
        )
    arch = facts.arch
    if arch not in PAIR_INPUTS:
        raise ControllerError(f"{source}: unknown arch {arch!r} in the model card")
    if list(facts.output_columns) != list(model.muscle_names):
        raise ControllerError(f"{source}: the card's output columns are not the model's muscle order")
    want = input_columns(PAIR_INPUTS[arch], model.muscle_names, takes_tone(facts))  # type: ignore[arg-type]
    if list(facts.input_columns) != want:
        raise ControllerError(f"{source}: the card's input columns are not those of arch {arch!r}")


def resolve_model_files(ref: str | Path) -> tuple[Path, Path]:
    """(model.onnx, model.json) from a model/run directory or a .onnx path with its model.json beside it."""
    path = Path(ref)
    if path.is_dir():
        onnx, card = path / "model.onnx", path / "model.json"
    else:
        onnx, card = path, path.with_name("model.json")
    if not onnx.is_file():
        raise ControllerError(f"no ONNX model at {onnx}")
    if not card.is_file():
        raise ControllerError(f"no model card (model.json) beside {onnx}")
    return onnx, card


_Infer = Callable[[np.ndarray], np.ndarray]


class NetworkController:
    """A trained network as the voluntary controller; `infer` maps (1, n_in) float32 to (1, n_muscles)."""

    def __init__(self, card: ModelCard | NetworkFacts, infer: _Infer, model: NeckModel, source: str, kind: str) -> None:
        self.facts = card if isinstance(card, NetworkFacts) else NetworkFacts.from_card(card)
        check_card_fits(self.facts, model, source)
        self.arch: str = self.facts.arch
        self.takes_tone = takes_tone(self.facts)
        self.name = f"{self.arch}:{self.facts.name}"
        self._infer = infer
        self._source = source
        self._kind = kind
        self.n_muscles = model.n_muscles

    @property
    def preferred_setpoint(self) -> Setpoint:
        """The 2006 shallow system assumed level shoulders; every other network is told the sensed tilt."""
        return "level" if self.arch == "shallow" else "sensed"

    def reset(self) -> None:
        pass

    def network_input(self, obs: Observation) -> np.ndarray:
        return input_row(self.arch, obs, self.takes_tone)

    def activations(self, obs: Observation) -> np.ndarray:
        out = np.asarray(self._infer(self.network_input(obs)), dtype=np.float64).reshape(-1)
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self._kind,
            "arch": self.arch,
            "source": self._source,
            "onnx_sha256": self.facts.onnx_sha256,
            "dataset": self.facts.dataset_id,
            "aggregation_rounds": self.facts.aggregation_rounds,
            "tone_input": self.takes_tone,
        }


def onnx_controller(ref: str | Path, model: NeckModel, *, threads: int = 1) -> NetworkController:
    """In-process ONNX Runtime (one thread by default: the loop is one core's work)."""
    import onnxruntime as ort

    onnx_path, card_path = resolve_model_files(ref)
    try:
        card = read_card(card_path)
        verify_onnx(card, onnx_path)
    except ModelCardError as exc:
        raise ControllerError(str(exc)) from exc
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    session = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    in_name, out_name = session.get_inputs()[0].name, session.get_outputs()[0].name

    def infer(x: np.ndarray) -> np.ndarray:
        return np.asarray(session.run([out_name], {in_name: x})[0])

    return NetworkController(card, infer, model, str(onnx_path), "onnx")


def api_controller(url: str, model: NeckModel, *, timeout_s: float = 5.0) -> NetworkController:
    """The same network served by the inference API: `http://host:port/MODEL[@vN]` (OIP v2, binary tensors);
    `timeout_s` bounds every request (the simulation service uses a short one so a lost API never stalls it)."""
    from neckhead.clients.inference import InferenceClient, InferenceError

    base, _, name = url.rstrip("/").rpartition("/")
    if not base or not name:
        raise ControllerError(f"API controller needs http://host:port/MODEL[@vN], got {url!r}")
    version: int | None = None
    if "@v" in name:
        name, _, v = name.partition("@v")
        if not v.isdigit():
            raise ControllerError(f"bad model version in {url!r}")
        version = int(v)
    client = InferenceClient(base, name, version=version, timeout_s=timeout_s)
    try:
        info = client.model_info()
    except InferenceError as exc:
        raise ControllerError(f"{url}: {exc}") from exc
    missing = [k for k in ("arch", "anatomy_hash", "input_columns", "output_columns") if k not in info]
    if missing:
        raise ControllerError(f"{url}: the server's model listing lacks {', '.join(missing)}")
    facts = NetworkFacts(
        name=str(info.get("name", name)),
        arch=str(info["arch"]),
        anatomy_hash=str(info["anatomy_hash"]),
        input_columns=tuple(info["input_columns"]),
        output_columns=tuple(info["output_columns"]),
        onnx_sha256=str(info.get("sha256", "")),
        dataset_id=str(info.get("dataset_id", "")),
        aggregation_rounds=int(info.get("aggregation_rounds", 0) or 0),
    )

    def infer(x: np.ndarray) -> np.ndarray:
        try:
            return client.infer(x)
        except InferenceError as exc:  # a server that went away mid-run: stop with its message, not a traceback
            raise ControllerError(f"{url}: {exc}") from exc

    return NetworkController(facts, infer, model, url, "api")


def build_controller(spec: str, model: NeckModel, *, api_timeout_s: float = 5.0) -> VoluntaryController:
    """`oracle`, `reflex` (reflex alone), a model directory / model.onnx, or an API URL (requests bounded by
    `api_timeout_s`)."""
    if spec == "oracle":
        return OracleController()
    if spec in ("reflex", "reflex_only"):
        return ReflexOnlyController(model.n_muscles)
    if spec.startswith(("http://", "https://")):
        return api_controller(spec, model, timeout_s=api_timeout_s)
    return onnx_controller(spec, model)
