# mypy only (tests/mypy.ini): the bare name by which tests import tests/unit/inference/test_inference_bad_input.py
# (pytest runs them with its directory on sys.path).
from tests.unit.inference.test_inference_bad_input import *  # noqa: F403 (a re-export)
