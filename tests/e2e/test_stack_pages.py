"""The pages under `neckhead up`'s one origin, in a real chromium: the viewer at `/` (a WebGL2 context, a canvas
that is not blank, frames over the proxied WebSocket) and the dashboard at `/console` (its health, its stream and
the registry's model), every request through nginx's prefixes (/api/sim/, /api/console/), none to a service's own
port. The stack runs on a private Redis and a registry with the tiny model (neckhead.bench.tiny_model)."""

from __future__ import annotations

import base64
import io
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
from e2e_support import OUT, WEB_DIST

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration" / "stack"))  # `neckhead up` helpers
from stack_helpers import ROOT, Up, clean_env

from neckhead.bench.redis_server import RedisServer
from neckhead.ports import free_port

pytestmark = pytest.mark.e2e

MODEL = "sda-tiny"
PREFIXES = ("/api/sim/", "/api/console/", "/api/inference/")


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """`neckhead up` on a free port: its origin, and the services' own ports (from its state file)."""
    import json

    from neckhead.bench.tiny_model import tiny_registry

    if not (WEB_DIST / "index.html").is_file() or not (WEB_DIST / "console" / "index.html").is_file():
        pytest.fail(f"the web app is not built ({WEB_DIST}): `npm run --prefix web build` (make setup)", pytrace=False)
    tmp = tmp_path_factory.mktemp("stack-pages")
    registry = Path(tiny_registry(tmp / "models", {MODEL: "sda"}).registry)
    redis = RedisServer(free_port(), tmp / "redis")
    redis.start()
    port = free_port()
    args = ["--port", str(port), "--registry", str(registry), "--data-root", str(tmp / "data")]
    args += ["--runs-root", str(tmp / "runs"), "--state-dir", str(tmp / "state")]
    up = Up(args, clean_env(NECKHEAD_BROKER_URL=redis.url, NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S="10"), ROOT)
    try:
        up.wait_for("(Ctrl-C stops)", 180.0)
        state = json.loads((tmp / "state" / "state.json").read_text())
        yield {"origin": f"http://127.0.0.1:{port}", "port": port, "ports": state["ports"], "up": up}
        assert up.stop() == 0, up.log()
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
        redis.stop()


class _Traffic:
    """Every request and WebSocket a page opens (its URL), to check that they all go through the one origin."""

    def __init__(self, page: Any) -> None:
        self.urls: list[str] = []
        self.errors: list[str] = []
        page.on("request", lambda r: self.urls.append(r.url))
        page.on("websocket", lambda ws: self.urls.append(ws.url))
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def check_one_origin(self, stack: dict[str, Any], api_prefix: str) -> None:
        """Every URL on the origin's port (never a service's own), every API call under a proxy prefix, the page's
        own API (`api_prefix`) among them."""
        ports = {urlsplit(u).port for u in self.urls if urlsplit(u).scheme in ("http", "https", "ws", "wss")}
        assert ports == {stack["port"]}, f"requests off the one origin: {self.urls}"
        assert not set(stack["ports"].values()) & ports  # never a service's own port
        api = [urlsplit(u).path for u in self.urls if "/v1/" in urlsplit(u).path or "/v2/" in urlsplit(u).path]
        assert all(p.startswith(PREFIXES) for p in api), api
        assert any(p.startswith(api_prefix + "/") for p in api), api
        assert not self.errors, self.errors


def test_the_viewer_at_the_root_draws_and_streams_through_the_proxy(
    browser_context: Any, stack: dict[str, Any]
) -> None:
    from PIL import Image, ImageStat

    page = browser_context.new_page()
    traffic = _Traffic(page)
    try:
        page.goto(f"{stack['origin']}/?fps=4")  # drawn 4 times a second: the frames are what is measured
        assert urlsplit(page.url).path == "/" and "api=/api/sim" in urlsplit(page.url).query  # nginx's redirect
        page.wait_for_function(
            "() => window.__neckhead && window.__neckhead.framesReceived > 20 && window.__neckhead.scene !== null",
            timeout=60_000,
        )
        hook = "() => window.__neckhead.{}"
        webgl = page.evaluate(hook.format("webgl"))
        assert webgl["version"] == 2 and webgl["renderer"], webgl
        assert page.evaluate(
            "() => document.getElementById('view').getContext('webgl2') instanceof WebGL2RenderingContext"
        )
        page.wait_for_function("() => window.__neckhead.renders > 3", timeout=20_000)
        png = base64.b64decode(page.evaluate(hook.format("canvasSnapshot()")).split(",", 1)[1])
        img = Image.open(io.BytesIO(png)).convert("RGBA")
        grey = Image.alpha_composite(Image.new("RGBA", img.size, (255, 255, 255, 255)), img).convert("L")
        OUT.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(OUT / "test_the_viewer_at_the_root_draws_and_streams_through_the_proxy.png"))
        assert ImageStat.Stat(grey).stddev[0] > 12.0, "the canvas looks blank"
        frame = page.evaluate(hook.format("lastFrame"))
        assert frame["seq"] > 20 and frame["controller"]["active"] == "sda", frame["controller"]
        sid = page.evaluate(hook.format("sessionId"))
        assert any(
            u.startswith(f"ws://127.0.0.1:{stack['port']}/api/sim/v1/sessions/{sid}/stream") for u in traffic.urls
        )
        traffic.check_one_origin(stack, "/api/sim")
    finally:
        page.close()


def test_the_dashboard_under_console_loads_its_data_through_the_proxy(
    browser_context: Any, stack: dict[str, Any]
) -> None:
    page = browser_context.new_page()
    traffic = _Traffic(page)
    try:
        page.goto(f"{stack['origin']}/console#models")
        assert urlsplit(page.url).path == "/console/" and "api=/api/console" in urlsplit(page.url).query
        page.wait_for_function("() => window.__console && window.__console.streamUp", timeout=30_000)
        assert page.evaluate("() => window.__console.prefix") == "/api/console"
        page.wait_for_function("() => window.__console.broker === 'up'", timeout=30_000)
        page.click("#tab-models")
        page.wait_for_selector("#page-models:not([hidden])")
        page.wait_for_function(
            f"() => [...document.querySelectorAll('#models tbody tr')].some(r => r.textContent.includes('{MODEL}'))",
            timeout=30_000,
        )
        page.screenshot(path=str(OUT / "test_the_dashboard_under_console_loads_its_data_through_the_proxy.png"))
        assert page.locator("#models-error").is_hidden()
        paths = {urlsplit(u).path for u in traffic.urls}
        assert {"/api/console/v1/health", "/api/console/v1/models", "/api/console/v1/events"} <= paths, paths
        traffic.check_one_origin(stack, "/api/console")
    finally:
        page.close()
