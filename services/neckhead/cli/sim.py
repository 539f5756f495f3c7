"""`neckhead sim`: the simulation service (the closed loop streamed to viewers), started after its flags check out."""

from __future__ import annotations

import argparse

from neckhead.cli.common import CliError, check_model_dir, settings_checked

CONTROLLER_WORDS = ("oracle", "reflex", "reflex_only")
SERVICE_MODULE = "neckhead.simulation.service"


def _check(args: argparse.Namespace) -> None:
    from neckhead.biomech.registry import REGISTRY

    if args.host is not None and not args.host.strip():
        raise CliError("--host: empty listen address")

    if args.model is not None and args.model not in REGISTRY:
        raise CliError(f"--model: unknown model {args.model!r}; registered: {', '.join(REGISTRY)}")
    if args.controllers is not None:
        _check_named_controllers(args.controllers)
    controller = args.controller
    if controller is None or controller in CONTROLLER_WORDS or controller in (args.controllers or {}):
        return
    if controller.startswith(("http://", "https://")):
        from urllib.parse import urlsplit

        parts = urlsplit(controller)
        if not parts.hostname or parts.path.strip("/") == "":
            raise CliError(f"--controller: an API controller is http://HOST:PORT/MODEL[@vN], got {controller!r}")
        return
    from pathlib import Path

    check_model_dir(Path(controller), "--controller")


def cmd_sim(args: argparse.Namespace) -> int:
    _check(args)
    try:
        from neckhead.simulation.service.server import run  # type: ignore[import-not-found, unused-ignore]
    except ModuleNotFoundError as exc:
        if exc.name is not None and (exc.name == SERVICE_MODULE or exc.name.startswith(SERVICE_MODULE + ".")):
            raise CliError(f"the simulation service is not installed (no module {exc.name})") from exc
        raise CliError(f"the simulation service needs {exc.name}, which is not installed") from exc
    given = {
        "host": args.host,
        "port": args.port,
        "controller": args.controller,
        "model": args.model,
        "controllers": args.controllers,
    }
    values = {k: v for k, v in given.items() if v is not None}  # the service's defaults for the rest
    with settings_checked():  # bad flags or NECKHEAD_SIM_* values: one error line before anything starts
        from neckhead.simulation.service.settings import SimSettings

        SimSettings(**values)
    code: int = run(**values)
    return code


def _check_named_controllers(named: dict[str, str]) -> None:
    for name, spec in named.items():
        if not name or not isinstance(spec, str) or not spec:
            raise CliError(
                f"--controllers: {name!r} needs a controller spec (oracle, reflex, a model directory or "
                "http://HOST:PORT/MODEL)"
            )
