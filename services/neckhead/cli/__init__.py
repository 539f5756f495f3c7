"""The `neckhead` command: thin commands over the core; every user-facing failure is one line and exit 2.

`main` parses, runs one command and turns a NeckheadError (any user-facing error of the package: bad input, a
missing file, a model that does not fit, an unreachable broker) into `neckhead: error: ...` on stderr and exit 2.
Anything else is a bug and keeps its traceback. Each command checks all of its arguments before long work starts.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from neckhead.cli.parser import build_parser
from neckhead.errors import NeckheadError

__all__ = ["build_parser", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        code: int = args.func(args)
        return code
    except KeyboardInterrupt:
        print("neckhead: interrupted; committed work is kept (datagen: `neckhead datagen resume DIR`)", file=sys.stderr)
        return 130
    except NeckheadError as exc:
        print(f"neckhead: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2


def _one_line(text: str) -> str:
    return " | ".join(line.strip() for line in text.splitlines() if line.strip()) or "(no message)"
