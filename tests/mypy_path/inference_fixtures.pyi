# mypy only (tests/mypy.ini): the bare name by which tests import tests/unit/inference/inference_fixtures.py
# (pytest runs them with its directory on sys.path).
from tests.unit.inference.inference_fixtures import *  # noqa: F403 (a re-export)
