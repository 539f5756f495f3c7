# mypy only (tests/mypy.ini): the bare name by which tests import tests/integration/storage/moto_helpers.py
# (pytest runs them with its directory on sys.path).
from tests.integration.storage.moto_helpers import *  # noqa: F403 (a re-export)
