# mypy only (tests/mypy.ini): the bare name by which tests import tests/e2e/e2e_support.py
# (pytest runs them with its directory on sys.path).
from tests.e2e.e2e_support import *  # noqa: F403 (a re-export)

# A star import leaves out private names: those that tests/e2e/conftest.py uses.
from tests.e2e.e2e_support import _env as _env
from tests.e2e.e2e_support import _stop as _stop
from tests.e2e.e2e_support import _wait_http as _wait_http
