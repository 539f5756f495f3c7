"""`python -m neckhead.simulation.service --host H --port P --controller C --controllers JSON --model NAME`."""

from __future__ import annotations

import argparse
import json

from neckhead.simulation.service.server import run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m neckhead.simulation.service", description=__doc__)
    parser.add_argument("--host")
    parser.add_argument("--port", type=int)
    parser.add_argument("--controller", help="default controller: oracle, reflex, a name of --controllers, a spec")
    parser.add_argument("--controllers", help='named controllers, JSON: {"sda": "http://127.0.0.1:8000/sda"}')
    parser.add_argument("--model", help="default model (neck72, neck6d)")
    parser.add_argument("--runner", choices=("process", "thread"))
    parser.add_argument("--max-sessions", type=int)
    parser.add_argument("--unpaced", action="store_true", help="sessions run as fast as they can (benchmarks)")
    args = parser.parse_args(argv)
    extra: dict[str, object] = {}
    if args.controllers:
        extra["controllers"] = json.loads(args.controllers)
    if args.runner:
        extra["runner"] = args.runner
    if args.max_sessions:
        extra["max_sessions"] = args.max_sessions
    if args.unpaced:
        extra["paced"] = False
    return run(host=args.host, port=args.port, controller=args.controller, model=args.model, **extra)


if __name__ == "__main__":
    raise SystemExit(main())
