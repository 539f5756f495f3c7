"""The inference service and its serve path run in an inference-only install: no torch, no MuJoCo imported."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

FORBIDDEN = ["torch", "mujoco", "neckhead.trainer", "neckhead.biomech", "neckhead.datagen", "celery", "scipy"]


def _run(code: str, *args: str) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def test_the_app_server_and_client_import_neither_torch_nor_mujoco() -> None:
    code = (
        "import json, sys\n"
        "import neckhead.inference.app, neckhead.inference.server, neckhead.clients.inference, neckhead.bench.api\n"
        f"print(json.dumps([m for m in {FORBIDDEN!r} if m in sys.modules]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []


def test_the_serve_command_imports_neither_torch_nor_mujoco(tmp_path: Path) -> None:
    code = (
        "import contextlib, io, json, sys\n"
        "from neckhead.cli import main\n"
        "err = io.StringIO()\n"
        "with contextlib.redirect_stderr(err):\n"
        "    rc = main(['serve', '--model', 'no-such-model', '--registry', sys.argv[1]])\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(json.dumps({'rc': rc, 'err': err.getvalue(), 'bad': bad}))\n"
    )
    result = _run(code, str(tmp_path / "registry"))
    assert result["bad"] == []
    assert result["rc"] == 2 and "no model named 'no-such-model'" in str(result["err"])


def test_the_client_needs_only_numpy_and_httpx() -> None:
    code = (
        "import json, sys\nimport neckhead.clients.inference\n"
        "print(json.dumps([m for m in ['onnxruntime', 'fastapi', 'starlette', 'neckhead.inference', 'torch', "
        "'mujoco'] if m in sys.modules]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []
