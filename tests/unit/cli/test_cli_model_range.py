"""`neckhead model info` says which registry entry a model is and the range every stage fits it with."""

from __future__ import annotations

import json

import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import neck6d_path
from neckhead.cli import main
from neckhead.data.grid import parse_grid


def test_model_info_of_neck6d_reports_its_registered_range_and_grid(
    neck6d: NeckModel, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["--mjcf", str(neck6d_path()), "--head-body", "skull", "--base-body", "spine"]
    assert main(["model", "info", "--json", *args]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["registered_as"] == "neck6d"
    assert info["range"]["head_deg"] == 25.0 and info["range"]["scenario_factor"] == 0.55
    grid = parse_grid(info["range"]["grid"])
    assert grid.yaw.stop_deg == grid.pitch.stop_deg == info["range"]["head_deg"]
    assert grid.shoulder_pitch.stop_deg == info["range"]["shoulders_deg"]


def test_model_info_of_the_built_in_model_reports_the_papers_range(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["registered_as"] == "neck72" and info["range"]["grid"] == "paper"
    assert info["range"]["head_deg"] == 50.0 and info["range"]["scenario_factor"] == 1.0
