"""The demo's last step: the trained model behind the inference API, driving a live session of the simulation
service, seen in the browser viewer (headless Chromium) while the doll is dragged 30° to the left.

It starts `neckhead serve` and `neckhead sim` on free loopback ports, opens the viewer, drags the doll with the
mouse, saves a screenshot and stops both services. Needs the built viewer (`web/dist`), Debian's chromium and the
Python playwright package, all of which `make setup` installs; without them it says what is missing.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from neckhead.bench.server_process import ServerProcess, ServerStartError, free_port

WEB_DIST = Path(__file__).resolve().parents[3] / "web" / "dist"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
]
DRAG_DEG = 30.0


class ViewerUnavailableError(RuntimeError):
    """Something the viewer step needs is not installed here."""


def missing_prerequisites() -> list[str]:
    """What `make setup` would install that this machine lacks."""
    missing = []
    if not (WEB_DIST / "index.html").is_file():
        missing.append(f"the built viewer ({WEB_DIST}: npm ci --prefix web && npm run --prefix web build)")
    if shutil.which("chromium") is None:
        missing.append("chromium (apt-get install -y chromium)")
    try:
        import playwright  # noqa: F401
    except ImportError:
        missing.append("the playwright Python package (pip install -e '.[dev]')")
    return missing


def _start_sim(controller: str, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    import httpx

    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "neckhead.cli",
        "sim",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--controllers",
        json.dumps({"sda": controller}),
        "--controller",
        "sda",
    ]
    with log.open("ab") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ServerStartError(f"neckhead sim exited with code {proc.returncode} (log: {log})")
        try:
            if httpx.get(f"{url}/v1/health/ready", timeout=1.0).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise ServerStartError(f"neckhead sim was not ready within 90 s (log: {log})")


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _hook(page: Any, expr: str) -> Any:
    return page.evaluate(f"() => window.__neckhead.{expr}")


def _drag_goal(page: Any, degrees_left: float) -> list[float]:
    """A point in the camera-facing drag plane through the doll, `degrees_left` further left seen from the eyes."""
    eyes, doll, cam = _hook(page, "eyesWorldPosition()"), _hook(page, "dollWorldPosition()"), _hook(page, "camera()")
    c = cam["direction"]
    az = math.atan2(doll[1] - eyes[1], doll[0] - eyes[0]) + math.radians(degrees_left)
    u = [math.cos(az), math.sin(az), 0.0]
    base = [eyes[0], eyes[1], doll[2]]
    r = sum(c[k] * (doll[k] - base[k]) for k in range(3)) / sum(c[k] * u[k] for k in range(3))
    return [base[k] + r * u[k] for k in range(3)]


def _drive_the_page(url: str, screenshot: Path, profile: Path) -> dict[str, float]:
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(profile),
            executable_path=exe,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 800},
        )
        try:
            page = ctx.new_page()
            page.goto(f"{url}/?scenario=doll_face")
            page.wait_for_function("() => window.__neckhead && window.__neckhead.framesReceived > 5", timeout=60_000)
            page.wait_for_function("() => window.__neckhead.lastFrame.simTime > 1.5", timeout=30_000)
            yaw0 = float(_hook(page, "lastFrame")["headYawDeg"])
            start = _hook(page, "dollScreenPosition()")
            goal = _hook(page, f"screenOf({_drag_goal(page, DRAG_DEG)})")
            page.mouse.move(start["x"], start["y"])
            page.mouse.down()
            page.mouse.move(goal["x"], goal["y"], steps=12)
            page.mouse.up()
            time.sleep(2.0)
            frame = _hook(page, "lastFrame")
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(screenshot))
            return {
                "head_yaw_before_deg": yaw0,
                "head_yaw_after_deg": float(frame["headYawDeg"]),
                "head_error_deg": float(frame["headErrorDeg"]),
                "frames_received": float(_hook(page, "framesReceived")),
            }
        finally:
            ctx.close()


def show_in_viewer(model_dir: Path, screenshot: Path, work: Path) -> dict[str, Any]:
    """Serve `model_dir`, run a live session on it through the API, drag the doll, save `screenshot`."""
    import httpx

    missing = missing_prerequisites()
    if missing:
        raise ViewerUnavailableError("the viewer step needs " + "; ".join(missing) + " (make setup installs them)")
    work.mkdir(parents=True, exist_ok=True)
    serve = ServerProcess(str(model_dir.resolve()), log_path=work / "serve.log")
    sim: subprocess.Popen[bytes] | None = None
    try:
        serve.wait_ready()
        name = httpx.get(f"{serve.url}/v1/models", timeout=10).json()["models"][0]["name"]
        controller = f"{serve.url}/{name}"
        sim, url = _start_sim(controller, work / "sim.log")
        result = _drive_the_page(url, screenshot, work / "chromium-profile")
        return {"controller": controller, "model": name, **result}
    finally:
        if sim is not None:
            _stop(sim)
        serve.stop()
