"""Fixtures of the viewer's end-to-end tests: the models, `neckhead serve`, the simulation service, chromium (see
e2e_support.py for what each runs)."""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_support import (
    CHROMIUM_ARGS,
    DEEP,
    OUT,
    ROOT,
    SHALLOW,
    VIEWPORT,
    WEB_DIST,
    Inference,
    Sim,
    Viewer,
    _env,
    _stop,
    _wait_http,
    free_port,
)

from neckhead.processes import die_with_parent

# --- the models and the two services -------------------------------------------------------------------------


@pytest.fixture(scope="session")
def e2e_registry(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """sda-tiny and shallow-tiny, trained on the tiny dataset (1,089 poses) and registered (the benches' helper)."""
    from neckhead.bench.tiny_model import tiny_registry

    models = tiny_registry(tmp_path_factory.mktemp("e2e-models"), {DEEP: "sda", SHALLOW: "shallow"})
    return Path(models.registry)


@pytest.fixture(scope="session")
def inference(e2e_registry: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Inference]:
    server = Inference(e2e_registry, free_port(), tmp_path_factory.mktemp("e2e-logs") / "inference.log")
    server.start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="session")
def sim(inference: Inference, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sim]:
    if not (WEB_DIST / "index.html").is_file():
        pytest.fail(
            f"the viewer is not built ({WEB_DIST} missing): run `npm ci --prefix web && npm run --prefix web "
            "build` (or `make setup`)",
            pytrace=False,
        )
    port = free_port()
    log = tmp_path_factory.mktemp("e2e-sim") / "sim.log"
    controllers = {"sda": f"{inference.url}/{DEEP}", "shallow": f"{inference.url}/{SHALLOW}"}
    cmd = [
        sys.executable,
        "-m",
        "neckhead.simulation.service",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--controller",
        "sda",
        "--controllers",
        json.dumps(controllers),
        "--max-sessions",
        "6",
    ]
    with log.open("ab") as fh:
        proc = subprocess.Popen(
            cmd,
            env=_env(NECKHEAD_SIM_WEB_DIR=str(WEB_DIST)),
            stdout=fh,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
            preexec_fn=die_with_parent,
        )
    try:
        _wait_http(f"http://127.0.0.1:{port}/v1/health/ready", proc, log, 90.0)
        yield Sim(port, log, proc)
    finally:
        _stop(proc)


# --- the browser ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")  # torn down after each module: its asyncio loop must not outlive the e2e tests
def browser_context(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium")
    if exe is None:
        pytest.fail(
            "chromium is not installed (Debian: apt-get install -y chromium; `make setup` does it)", pytrace=False
        )
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=exe,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport=VIEWPORT,  # type: ignore[arg-type]
        )
        try:
            yield ctx
        finally:
            ctx.close()


@pytest.fixture
def open_viewer(browser_context: Any, sim: Sim, request: pytest.FixtureRequest) -> Iterator[Callable[..., Viewer]]:
    """Opens viewer tabs (each on a new session unless `session=` is given); closes them and deletes their
    sessions afterwards; the first tab's screenshot goes to out/e2e/<test name>.png unless the test took one."""
    viewers: list[Viewer] = []

    def _open(**params: str) -> Viewer:
        v = Viewer(browser_context.new_page(), sim)
        viewers.append(v)
        return v.open(**params)

    yield _open
    name = request.node.name
    if viewers and not (OUT / f"{name}.png").exists():
        with contextlib.suppress(Exception):
            viewers[0].screenshot(name)
    for v in viewers:
        with contextlib.suppress(Exception):
            sid = v.hook("sessionId")
            v.page.close()
            if sid:
                sim.delete(sid)
    for v in viewers:
        assert not v.errors, f"page errors: {v.errors}"


@pytest.fixture(autouse=True)
def _fresh_screenshot(request: pytest.FixtureRequest) -> None:
    """A stale screenshot from an earlier run must not stand in for this one."""
    with contextlib.suppress(FileNotFoundError):
        (OUT / f"{request.node.name}.png").unlink()
