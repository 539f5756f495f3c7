# mypy only (tests/mypy.ini): the bare name by which tests import tests/unit/modelcard/test_modelcard_registry.py
# (pytest runs them with its directory on sys.path).
from tests.unit.modelcard.test_modelcard_registry import *  # noqa: F403 (a re-export)
