# mypy only (tests/mypy.ini): the bare name by which tests import tests/integration/simulation/helpers.py
# (pytest runs them with its directory on sys.path).
from tests.integration.simulation.helpers import *  # noqa: F403 (a re-export)
