"""The closed loop's rollout pinned: a short wagon_ride must match, to 1e-9, what the loop computed before the
per-step speedups (issue 15's real-time factor), so a faster hot path cannot change a result.

`pinned/wagon_ride_0.6s.json` was recorded by running this scenario (0.6 s: the base drive on a moving wagon with
tilting shoulders, the eyes in saccades and pursuit, the oracle's static optimum and the reflex each tick) on the
commit named in the file, before any of the speedups.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, ReflexOnlyController
from neckhead.simulation.scenario import load_scenario

PIN = Path(__file__).parent / "pinned" / "wagon_ride_0.6s.json"
ATOL = 1e-9


def _pin() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(PIN.read_text())
    return data


@pytest.mark.parametrize("controller", ["oracle", "reflex_only"])
def test_a_short_wagon_ride_reproduces_the_pre_speedup_rollout_within_1e_9(neck72: NeckModel, controller: str) -> None:
    pin = _pin()
    expected = pin["runs"][controller]
    ctrl = OracleController() if controller == "oracle" else ReflexOnlyController(neck72.n_muscles)
    loop = ClosedLoop(neck72, ctrl, LoopSettings())
    rollout = loop.run(load_scenario(pin["scenario"]), until_s=pin["until_s"])
    assert not rollout.collapsed
    got = {
        "head_error_deg": rollout.head_error_deg,
        "gaze_error_deg": rollout.gaze_error_deg,
        "base_m": rollout.base_m,
        "base_error": rollout.base_error,
        "specific_force_world": rollout.specific_force_world,
        "head_world_deg": rollout.head_world_deg,
        "activations_last": rollout.activations[-1],
        "qpos": loop.data.qpos,
        "qvel": loop.data.qvel,
        "act": loop.data.act,
    }
    for key, value in got.items():
        np.testing.assert_allclose(value, np.asarray(expected[key]), rtol=0.0, atol=ATOL, err_msg=key)
    assert rollout.saccade.tolist() == expected["saccade"]
    assert rollout.saccade.any()  # the pin covers the eyes' saccades, not only fixation
