"""`neckhead serve`: uvicorn (uvloop + httptools, one worker) around the app, with a graceful drain.

Start-up: settings are validated, every model reference is resolved and its files checked (a bad reference or a
sha256 mismatch stops here, before anything listens), then uvicorn listens: live at once, ready when the models
are loaded and warmed up. On SIGTERM/SIGINT the server reports not ready, stops accepting connections, lets the
requests in flight finish (up to `drain_timeout_s`), and exits.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator
from types import FrameType

import uvicorn

from neckhead.inference.app import build_manager, create_app
from neckhead.inference.logs import configure_logging
from neckhead.inference.models import ModelManager
from neckhead.inference.settings import InferenceSettings

log = logging.getLogger("neckhead.inference.server")


class DrainingServer(uvicorn.Server):
    """A uvicorn server that marks the models draining (readiness false) as soon as a stop signal arrives."""

    def __init__(self, config: uvicorn.Config, manager: ModelManager) -> None:
        super().__init__(config)
        self.manager = manager
        self.fatal: BaseException | None = None

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if not self.manager.draining:
            log.info("stop signal: draining in-flight requests", extra={"signal": signal.Signals(sig).name})
        self.manager.draining = True
        super().handle_exit(sig, frame)

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        """uvicorn's, except that a drained stop exits normally (uvicorn re-raises the signal afterwards)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = {sig: signal.signal(sig, self.handle_exit) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def stop_fatal(self, exc: BaseException) -> None:
        self.fatal = exc
        self.should_exit = True


def run(settings: InferenceSettings) -> int:
    """Serve until stopped; 0 after a clean stop, 1 if the models could not be loaded."""
    configure_logging(settings.log_level, settings.log_json)
    manager = build_manager(settings)
    manager.resolve_all(settings.models)  # fail fast on a bad reference or a file that disagrees with its card
    holder: list[DrainingServer] = []
    app = create_app(settings, manager, on_fatal=lambda exc: holder[0].stop_fatal(exc))
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        loop="uvloop",
        http="httptools",
        lifespan="on",
        access_log=False,
        log_config=None,
        workers=1,
        timeout_graceful_shutdown=int(max(1, round(settings.drain_timeout_s))),
        timeout_keep_alive=int(max(1, round(settings.keep_alive_s))),
        server_header=False,
        proxy_headers=settings.proxy_headers,
        forwarded_allow_ips=settings.forwarded_allow_ips,
    )
    server = DrainingServer(config, manager)
    holder.append(server)
    log.info(
        "starting",
        extra={
            "host": settings.host,
            "port": settings.port,
            "models": list(settings.models),
            "env": settings.env,
            "admin": settings.admin_enabled,
        },
    )
    server.run()
    if server.fatal is not None:
        log.error("stopped: the models could not be loaded", extra={"error": str(server.fatal)})
        return 1
    return 0
