"""The statics' OpenSim-assumption settings: off by default (today's numbers and job identity), and when on, no
passive fibre force and an activation floor."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import StaticOptimizer, StaticsSettings

EQUAL = StaticsSettings(passive_fibre_force=False, min_activation=0.01)


def test_default_settings_keep_their_saved_form() -> None:
    assert StaticsSettings().to_dict() == {
        "solver": "daqp",
        "feasibility_tol_nm": 1e-6,
        "infeasible_penalty": 1e6,
        "warm_start": True,
    }
    assert StaticsSettings(**StaticsSettings().to_dict()) == StaticsSettings()
    assert StaticsSettings(**EQUAL.to_dict()) == EQUAL
    assert EQUAL.to_dict()["min_activation"] == 0.01 and EQUAL.to_dict()["passive_fibre_force"] is False


def test_a_bad_activation_floor_is_refused() -> None:
    with pytest.raises(ValueError, match="min_activation"):
        StaticsSettings(min_activation=1.0)


def test_equal_assumptions_drop_passive_force_and_floor_activations(neck6d: NeckModel) -> None:
    default, equal = StaticOptimizer(neck6d), StaticOptimizer(neck6d, EQUAL)
    qpos = default.pose_qpos(0.1, -0.05)
    p0, p1 = default.problem(qpos), equal.problem(qpos)
    np.testing.assert_array_equal(p0.E, p1.E)
    np.testing.assert_array_equal(p1.bias, 0.0)
    assert np.any(p0.bias != 0.0)  # the default counts passive fibre force (neck6d has some)
    act, _res, feasible, _ = equal.solve_problem(p1)
    assert feasible and act.min() >= 0.01 - 1e-9
    np.testing.assert_allclose(p1.E @ act, p1.r, atol=1e-6)
