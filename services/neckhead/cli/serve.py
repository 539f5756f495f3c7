"""`neckhead serve`: the inference API (inference-only install: no MuJoCo, no torch imported here)."""

from __future__ import annotations

import argparse
from typing import Any

from neckhead.cli.common import CliError, settings_error


def cmd_serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from neckhead.inference.server import run
    from neckhead.inference.settings import InferenceSettings

    if args.registry is not None and not args.registry.is_dir():
        raise CliError(f"--registry: no registry directory at {args.registry}")
    overrides: dict[str, Any] = {}
    for flag, name in (("model", "models"), ("registry", "registry_dir"), ("host", "host"), ("port", "port")):
        if getattr(args, flag) is not None:
            overrides[name] = getattr(args, flag)
    try:
        settings = InferenceSettings(**overrides)
    except ValidationError as exc:
        raise settings_error(exc) from exc
    return run(settings)  # resolves every model (a RegistryError / ModelLoadError) before it listens
