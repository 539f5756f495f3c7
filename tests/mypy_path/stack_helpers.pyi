# mypy only (tests/mypy.ini): the bare name by which tests import tests/integration/stack/stack_helpers.py
# (pytest runs them with its directory on sys.path).
from tests.integration.stack.stack_helpers import *  # noqa: F403 (a re-export)
