"""`neckhead console`: the farm's and the trainer's dashboard backend (FastAPI; no torch, no MuJoCo imported)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from neckhead.cli.common import settings_checked


def cmd_console(args: argparse.Namespace) -> int:
    import uvicorn

    from neckhead.console.app import create_app
    from neckhead.console.settings import ConsoleSettings

    overrides: dict[str, Any] = {}
    for flag, name in (
        ("host", "host"),
        ("port", "console_port"),
        ("broker", "broker_url"),
        ("data_root", "data_root"),
        ("runs_root", "runs_root"),
        ("registry", "registry_dir"),
        ("inference_url", "inference_url"),
    ):
        if getattr(args, flag, None) is not None:
            overrides[name] = getattr(args, flag)
    if overrides.get("broker_url") == "embedded":
        overrides["broker_url"] = None
    with settings_checked():
        settings = ConsoleSettings(**overrides)
    app = create_app(settings)
    print(
        f"neckhead console on http://{settings.host}:{settings.console_port} (env {settings.env}, broker "
        f"{app.state.console.train_settings.describe_broker()}, data {settings.data_root}, runs "
        f"{settings.runs_root}, registry {settings.registry_dir})",
        file=sys.stderr,
    )
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.console_port,
        log_level="warning",
        access_log=False,
        timeout_graceful_shutdown=3,
    )
    return 0
