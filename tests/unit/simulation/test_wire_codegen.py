"""The committed protobuf code (neckhead.simulation.wire.sim_pb2) is protoc's output for proto/neckhead/v1/sim.proto."""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def _gen_proto() -> object:
    spec = importlib.util.spec_from_file_location("gen_proto", ROOT / "scripts" / "gen_proto.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_proto"] = module
    spec.loader.exec_module(module)
    return module


def test_generated_python_matches_the_proto() -> None:
    gen = _gen_proto()
    with tempfile.TemporaryDirectory() as tmp:
        generated = gen.generate(Path(tmp))  # type: ignore[attr-defined]
    assert set(generated) == {"sim_pb2.py", "sim_pb2.pyi"}
    diffs = gen.stale(generated)  # type: ignore[attr-defined]
    assert not diffs, "the committed protobuf code is stale; run `make proto`:\n" + "\n".join(diffs)[:4000]


def test_a_stale_file_is_detected(tmp_path: Path) -> None:
    gen = _gen_proto()
    with tempfile.TemporaryDirectory() as tmp:
        generated = gen.generate(Path(tmp))  # type: ignore[attr-defined]
    for name, text in generated.items():
        (tmp_path / name).write_text(text)
    assert gen.stale(generated, tmp_path) == []  # type: ignore[attr-defined]
    (tmp_path / "sim_pb2.py").write_text(generated["sim_pb2.py"].replace("proto3", "proto2"))
    assert len(gen.stale(generated, tmp_path)) == 1  # type: ignore[attr-defined]


def test_the_generated_module_round_trips_a_frame() -> None:
    from neckhead.simulation.wire import sim_pb2 as pb

    msg = pb.ServerMessage(frame=pb.Frame(seq=7, body_pos=[1.0, 2.0, 3.0], last_command_seq=4))
    back = pb.ServerMessage.FromString(msg.SerializeToString())
    assert back.WhichOneof("kind") == "frame" and back.frame.seq == 7 and list(back.frame.body_pos) == [1.0, 2.0, 3.0]
