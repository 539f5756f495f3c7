"""`neckhead serve`: the inference API (inference-only install: no MuJoCo, no torch imported here)."""

from __future__ import annotations

import argparse
from typing import Any

from neckhead.cli.common import settings_checked


def cmd_serve(args: argparse.Namespace) -> int:
    from neckhead.inference.app import build_manager
    from neckhead.inference.server import run
    from neckhead.inference.settings import InferenceSettings

    overrides: dict[str, Any] = {}
    for flag, name in (("model", "models"), ("registry", "registry_dir"), ("host", "host"), ("port", "port")):
        if getattr(args, flag) is not None:
            overrides[name] = getattr(args, flag)
    with settings_checked():
        settings = InferenceSettings(**overrides)
    build_manager(settings).resolve_all(settings.models)  # a bad reference fails here, before logging is set up
    return run(settings)
