"""The `neckhead` command: contracts others rely on, and bad input that fails cleanly and writes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import pytest

from neckhead.biomech.registry import neck6d_path
from neckhead.cli import main


def test_model_info_json_reports_72_muscles_8_ball_joints_24_dofs_and_eyes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["muscles"]["total"] == 72
    assert info["muscles"]["by_layer"] == {"superficial": 12, "intermediate": 12, "deep": 48}
    assert info["n_ball_joints"] == 8
    assert info["neck_dofs"] == 24
    assert info["eyes"]["dofs"] == 4
    assert len(info["anatomy_hash"]) == 64


def test_model_export_writes_an_mjcf_that_mujoco_loads(tmp_path: Path) -> None:
    out = tmp_path / "neck72.xml"
    assert main(["model", "export", str(out)]) == 0
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nu == 76  # 72 muscles + 4 eye servos


def test_solve_json_gives_a_feasible_pose_with_72_activations(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["solve", "--yaw-deg", "20", "--pitch-deg", "-10", "--shoulder-pitch-deg", "10", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert out["feasible"] is True
    assert out["residual_nm"] <= 1e-6
    assert len(out["activations"]) == 72


@pytest.mark.parametrize(
    "args, message",
    [
        (["solve", "--yaw-deg", "95", "--pitch-deg", "0"], "outside the model's range"),
        (["solve", "--yaw-deg", "0", "--pitch-deg", "-75"], "outside the model's range"),
        (["solve", "--yaw-deg", "0", "--pitch-deg", "0", "--shoulder-roll-deg", "60"], "outside ±45"),
        (["model", "info", "--mjcf", "/nonexistent/model.xml", "--head-body", "a", "--base-body", "b"], "not found"),
        (["model", "info", "--mjcf", "/nonexistent/model.xml"], "needs --head-body and --base-body"),
    ],
)
def test_bad_input_exits_nonzero_with_a_clear_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_nan_angle_is_rejected_by_the_parser_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "--yaw-deg", "nan", "--pitch-deg", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("neckhead: error: solve: argument --yaw-deg: must be finite") and err.count("\n") == 1


def test_export_with_unknown_body_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "byom.xml"
    rc = main(
        ["model", "export", str(out), "--mjcf", str(neck6d_path()), "--head-body", "nohead", "--base-body", "spine"]
    )
    assert rc == 2
    assert "head body 'nohead' not found" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_bench_statics_writes_figures_for_a_small_run(tmp_path: Path) -> None:
    out = tmp_path / "statics.json"
    assert main(["bench", "statics", "--out", str(out), "--samples", "200", "--hold-poses", "2"]) == 0
    result = json.loads(out.read_text())
    summary = result["summary"]
    assert summary["samples_per_s"] > 0
    assert summary["residual_nm_feasible_max"] <= 1e-6
    assert result["qp_solvers"]["osqp"]["max_abs_diff_vs_daqp_warm"] < 1e-3
    assert result["hold"]["poses"] == 2
