"""The optional /v1 `tone` field: a model with a tone input takes it (0 when left out, one number for a whole batch,
bounds checked); a model without one refuses it rather than ignore it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from neckhead.data.pairs import input_columns
from neckhead.inference.fields import FieldError, assemble, plan_inputs

MUSCLES = [f"m{k}" for k in range(72)]
TONED = plan_inputs(input_columns("activations", MUSCLES, tone=True), MUSCLES)
PLAIN = plan_inputs(input_columns("activations", MUSCLES), MUSCLES)
STATE = {"gaze_error_deg": [10.0, -5.0], "activations": [0.1] * 72}


def _x(body: dict[str, Any], plan: Any = TONED) -> np.ndarray:
    return assemble(plan, body, "m", max_batch=64)[0]


def test_a_tone_model_plans_75_columns_with_tone_last() -> None:
    assert TONED.n_in == 75 and TONED.names == ("gaze_error_deg", "activations", "tone")
    assert PLAIN.n_in == 74 and "tone" not in PLAIN.names


def test_the_tone_fills_the_last_column_and_defaults_to_zero() -> None:
    assert _x({**STATE, "tone": [0.7]})[0, -1] == pytest.approx(0.7)
    assert _x({**STATE, "tone": 0.7})[0, -1] == pytest.approx(0.7)
    left_out = _x(STATE)
    assert left_out.shape == (1, 75) and left_out[0, -1] == 0.0
    assert np.array_equal(left_out[0, :74], _x(STATE, PLAIN)[0])


def test_one_tone_number_applies_to_every_state_of_a_batch_and_rows_may_differ() -> None:
    batch = {"gaze_error_deg": [[1.0, 2.0]] * 3, "activations": [[0.1] * 72] * 3}
    assert list(_x({**batch, "tone": 0.25})[:, -1]) == [0.25] * 3
    assert list(_x({**batch, "tone": [[0.0], [0.5], [1.0]]})[:, -1]) == [0.0, 0.5, 1.0]
    assert list(_x(batch)[:, -1]) == [0.0] * 3


@pytest.mark.parametrize(
    ("tone", "needle"),
    [(1.5, "tone"), (-0.1, "tone"), ([0.2, 0.3], "tone must be 1 numbers"), ("tense", "tone"), (True, "tone")],
)
def test_a_bad_tone_is_refused_naming_the_field(tone: Any, needle: str) -> None:
    with pytest.raises(FieldError, match=needle):
        _x({**STATE, "tone": tone})


def test_a_model_without_a_tone_input_refuses_a_tone() -> None:
    with pytest.raises(FieldError, match="no tone input"):
        _x({**STATE, "tone": 0.5}, PLAIN)
