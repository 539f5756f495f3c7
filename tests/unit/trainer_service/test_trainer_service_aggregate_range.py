"""A submitted aggregation rolls out inside the model's declared range, as the in-process `train --aggregate` does."""

from __future__ import annotations

import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import REGISTRY, model_range, neck6d_path
from neckhead.trainer_service.core import _aggregate_inputs


def test_a_submitted_aggregation_on_neck72_keeps_the_default_head_range() -> None:
    settings, model = _aggregate_inputs({"rounds": 1})
    assert settings.loop.head_range_deg == model_range(model).head_deg


def test_a_submitted_aggregation_on_neck6d_clamps_the_loop_to_its_declared_head_range(neck6d: NeckModel) -> None:
    entry = REGISTRY["neck6d"]
    ref = {"mjcf": str(neck6d_path()), "head_body": entry.head_body, "base_body": entry.base_body}
    settings, model = _aggregate_inputs({"rounds": 1, "model": ref})
    assert settings.loop.head_range_deg == pytest.approx(25.0) == model_range(model).head_deg
