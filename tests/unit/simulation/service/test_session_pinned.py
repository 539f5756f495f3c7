"""The live session's frames and recording pinned: 0.6 s of an oracle session on `wagon_sway` under every kind of
live command (doll moved and released, shoulders tilted and back, the wagon moved and released, a tone) must
give the frames and recording rows recorded before the per-tick speedups (the world read once a tick, the face's
history in arrays, the tendon paths gathered at once), so a faster tick cannot change what a viewer sees.

`pinned/session_wagon_sway_0.6s.json` was recorded by `record()` on the commit named in the file, before the
speedups: `PYTHONPATH=<that tree>/services .venv/bin/python tests/unit/simulation/service/test_session_pinned.py`.
Frame fields are float32 on the wire (compared to 1e-6 relative); the recording's float64 rows to 1e-9, as the
loop's pin (tests/unit/simulation/test_loop_pinned.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.service.session import Session, SessionConfig
from neckhead.simulation.wire import sim_pb2 as pb

PIN = Path(__file__).parents[1] / "pinned" / "session_wagon_sway_0.6s.json"
SCENARIO = "wagon_sway"
TICKS = 60
FULL_EVERY = 20
"""Every this many frames the whole frame (bodies, tendon paths) and recording row are pinned, else the scalars."""
SCALARS = (
    "sim_time_s",
    "shoulder_pitch_deg",
    "shoulder_roll_deg",
    "head_error_deg",
    "gaze_error_deg",
    "head_yaw_deg",
    "head_pitch_deg",
    "tone",
    "last_command_seq",
)
VECTORS = ("face_weights", "target_m", "base_m", "specific_force_m_s2", "eye_angles_deg")
BULK = ("body_pos", "body_quat", "tendon_points", "tendon_point_counts")


def _script() -> dict[int, pb.ClientMessage]:
    """The live commands, by the tick before which each is applied."""
    return {
        3: pb.ClientMessage(seq=1, move_target=pb.MoveTarget(position_m=[0.6, 0.2, 1.7])),
        10: pb.ClientMessage(seq=2, set_shoulders=pb.SetShoulders(pitch_deg=10.0, roll_deg=-5.0)),
        18: pb.ClientMessage(seq=3, set_base=pb.SetBase(position_m=[0.1, 0.05, 0.0])),
        26: pb.ClientMessage(seq=4, set_tone=pb.SetTone(tone=0.5)),
        34: pb.ClientMessage(seq=5, release_target=pb.ReleaseTarget()),
        42: pb.ClientMessage(seq=6, release_base=pb.ReleaseBase()),
        50: pb.ClientMessage(seq=7, set_shoulders=pb.SetShoulders(pitch_deg=0.0, roll_deg=0.0)),
    }


def _f32(values: Any) -> list[float]:
    """float32 values as their shortest decimal (parsed back to float32, the same float32)."""
    return [float(str(np.float32(v))) for v in np.asarray(values, dtype=np.float32).ravel()]


def record(model: NeckModel) -> dict[str, Any]:
    """Run the session and keep what the pin compares (frames after every tick, recording rows)."""
    session = Session(SessionConfig(session_id="pin", controller="oracle", scenario=SCENARIO, paced=False), model=model)
    script = _script()
    frames: list[dict[str, Any]] = []
    for k in range(TICKS):
        if k in script:
            assert session.apply(script[k]) is None
        session.tick()
        f = pb.ServerMessage.FromString(session.frame_bytes()).frame
        row: dict[str, Any] = {key: _f32([getattr(f, key)])[0] for key in SCALARS if key != "last_command_seq"}
        row["last_command_seq"] = int(f.last_command_seq)
        row["base_live"] = bool(f.base_live)
        row.update({key: _f32(getattr(f, key)) for key in VECTORS})
        assert f.activation_encoding == pb.ACTIVATION_ENCODING_UINT8
        row["activations"] = list(f.activations)  # round(255 a), as on the wire
        if k % FULL_EVERY == FULL_EVERY - 1:
            row.update({key: _f32(getattr(f, key)) for key in BULK if key != "tendon_point_counts"})
            row["tendon_point_counts"] = list(f.tendon_point_counts)
        frames.append(row)
    table = session.recording.table()
    rows = {str(k): table.data[k].tolist() for k in range(0, table.rows, FULL_EVERY)}
    rows[str(table.rows - 1)] = table.data[-1].tolist()
    return {"scenario": SCENARIO, "ticks": TICKS, "frames": frames, "recording_rows": rows}


def _pin() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(PIN.read_text())
    return data


@pytest.fixture(scope="module")
def recorded(neck72: NeckModel) -> dict[str, Any]:
    return record(neck72)


def test_the_session_frames_reproduce_the_pre_speedup_frames(recorded: dict[str, Any]) -> None:
    expected = _pin()["frames"]
    assert len(recorded["frames"]) == len(expected) == TICKS
    for k, (got, want) in enumerate(zip(recorded["frames"], expected, strict=True)):
        assert set(got) == set(want), k
        for key, value in want.items():
            if key in ("last_command_seq", "base_live", "tendon_point_counts"):
                assert got[key] == value, (k, key)
            elif key == "activations":  # round(255 a): within one step (a rounding at the half on another CPU)
                np.testing.assert_allclose(got[key], value, rtol=0.0, atol=1, err_msg=f"frame {k} {key}")
            else:
                np.testing.assert_allclose(
                    np.float32(got[key]), np.float32(value), rtol=1e-6, atol=1e-7, err_msg=f"frame {k} {key}"
                )


def test_the_session_recording_reproduces_the_pre_speedup_rows(recorded: dict[str, Any]) -> None:
    expected = _pin()["recording_rows"]
    assert set(recorded["recording_rows"]) == set(expected)
    for k, want in expected.items():
        np.testing.assert_allclose(recorded["recording_rows"][k], want, rtol=0.0, atol=1e-9, err_msg=f"row {k}")


def test_the_pinned_session_covers_every_live_command_and_the_wagon(recorded: dict[str, Any]) -> None:
    """The pin is only worth its commands: each applied (the last seq), the wagon held live and then released."""
    frames = recorded["frames"]
    assert frames[-1]["last_command_seq"] == len(_script())
    assert any(f["base_live"] for f in frames) and not frames[-1]["base_live"]
    assert frames[-1]["tone"] == pytest.approx(0.5)


if __name__ == "__main__":  # record the pin from this tree (see the module docstring)
    from neckhead.biomech.model import builtin_model

    out = record(builtin_model())
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
    out = {"commit": commit, **out}
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else PIN
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print(f"wrote {path} ({path.stat().st_size} bytes)")
