"""The inference image's dependencies: a fresh venv with `.[inference,s3]` only serves, with no torch, MuJoCo or
scipy, and can read a registry on s3://.

The image (infra/Dockerfile, target `inference`) installs exactly these extras; the core `dependencies` no longer
carry the physics (it moved to the `physics` extra), so this is what keeps the image slim.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

PROBE = textwrap.dedent("""
    import importlib.util, json
    from fastapi import FastAPI
    from neckhead.inference.app import create_app
    from neckhead.inference.settings import InferenceSettings
    from neckhead.cli import build_parser

    app = create_app(InferenceSettings(models=["sda"]))
    args = build_parser().parse_args(["serve", "--host", "0.0.0.0", "--port", "8000"])
    absent = {name: importlib.util.find_spec(name) is None for name in ("torch", "mujoco", "scipy", "daqp", "celery")}
    from neckhead.modelcard.registry import Registry
    remote = Registry("s3://neckhead-probe/models").is_remote  # s3fs imports: a registry on S3 can be opened
    kind = "FastAPI" if isinstance(app, FastAPI) else type(app).__name__  # the hot path's InferenceApp is one
    print(json.dumps({"app": kind, "command": args.command, "absent": absent, "s3": remote}))
""")


@pytest.mark.slow
def test_the_inference_extras_alone_create_the_app_without_torch_mujoco_or_scipy(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    # A copy of the sources, so the build writes nothing into the work tree (build/, *.egg-info).
    src = tmp_path / "src"
    shutil.copytree(ROOT / "services", src / "services", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    env = {**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", f"{src}[inference,s3]"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert install.returncode == 0, install.stderr[-4000:]
    probe = subprocess.run(
        [str(python), "-c", PROBE],
        capture_output=True,
        text=True,
        timeout=120,
        env={**env, "NECKHEAD_ENV": "dev"},
        cwd=tmp_path,
    )
    assert probe.returncode == 0, probe.stderr[-4000:]

    result = json.loads(probe.stdout.strip().splitlines()[-1])
    assert result["app"] == "FastAPI" and result["command"] == "serve"
    assert result["absent"] == {"torch": True, "mujoco": True, "scipy": True, "daqp": True, "celery": True}
    assert result["s3"] is True
