"""The one base of every user-facing error in neckhead."""

from __future__ import annotations


class NeckheadError(Exception):
    """A user-facing error: printed as one `neckhead: error: …` line, exit 2, no traceback.

    Raise a subclass for anything the user can fix (bad input, a missing file, an unreachable broker, a model that
    does not fit); any other exception is a bug and keeps its traceback.
    """
