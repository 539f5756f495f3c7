"""`make demo` runs the whole pipeline: statics, hold, a dataset on the embedded farm, a trained model, the closed loop,
and the live viewer."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path


def test_quick_demo_runs_from_the_farm_to_the_live_viewer(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_EMBEDDED_DIR": str(tmp_path / "embedded"), "NECKHEAD_QUEUE": f"demo-{uuid.uuid4().hex}"})
    shot = tmp_path / "viewer.png"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "neckhead.cli",
            "demo",
            "--quick",
            "--data",
            str(tmp_path / "d"),
            "--run",
            str(tmp_path / "r"),
            "--viewer-shot",
            str(shot),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "complete: 1,089 poses" in result.stdout
    assert "datagen tiny" in result.stderr  # the progress bar
    assert (tmp_path / "d" / "manifest.json").is_file()
    assert "test activation RMSE" in result.stdout
    assert (tmp_path / "r" / "model.onnx").is_file() and (tmp_path / "r" / "model.json").is_file()
    assert "closed loop: scenario varying_shoulders" in result.stdout
    assert "SdA (static pairs)" in result.stdout and "head RMS" in result.stdout
    # the last step: served by the inference API, live in the simulation service, seen in the browser viewer
    assert "the head turned from" in result.stdout, result.stdout[-2000:]
    assert shot.is_file() and shot.stat().st_size > 20_000
    assert "open it yourself: `neckhead serve" in result.stdout
