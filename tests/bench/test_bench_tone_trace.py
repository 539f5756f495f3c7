"""`command_trace`: a controller's command beside the oracle's label through a push, and the label commanded inside a
window (issue 16 §2's diagnosis of the learned tone)."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.bench.tone import ToneBenchConfig, command_trace
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.simulation.loop import OracleController, ReflexOnlyController

SHORT = ToneBenchConfig(hold_s=0.3, after_s=0.4)


@pytest.fixture(scope="module")
def neck72() -> NeckModel:
    return builtin_model()


def test_the_trace_holds_each_ticks_command_beside_its_label(neck72: NeckModel) -> None:
    trace = command_trace(neck72, ReflexOnlyController(neck72.n_muscles), SHORT, "forward", 1.0)
    n = round((SHORT.hold_s + SHORT.push_s + SHORT.after_s) * SHORT.loop.control_hz)
    assert trace["command"].shape == trace["label"].shape == trace["fed"].shape == (n, 72)
    assert trace["t_s"][0] == pytest.approx(-SHORT.hold_s)
    assert not trace["command"].any()  # the reflex-only controller commands nothing
    assert 0.45 < float(trace["label"].mean()) < 0.6  # the oracle's label holds tone 1's co-contraction


def test_commanding_the_label_throughout_reproduces_the_oracles_push(neck72: NeckModel) -> None:
    oracle = command_trace(neck72, OracleController(), SHORT, "forward", 1.0)
    labelled = command_trace(neck72, ReflexOnlyController(neck72.n_muscles), SHORT, "forward", 1.0, (-1.0, 10.0))
    assert np.array_equal(labelled["deflection_deg"], oracle["deflection_deg"])
    assert np.array_equal(labelled["command"], labelled["label"])


def test_the_label_inside_a_window_changes_the_response_only_once_the_window_opens(neck72: NeckModel) -> None:
    reflex = ReflexOnlyController(neck72.n_muscles)
    plain = command_trace(neck72, reflex, SHORT, "forward", 0.0)
    windowed = command_trace(neck72, reflex, SHORT, "forward", 0.0, (0.05, 0.1))
    opens = round(0.05 / SHORT.loop.physics_dt_s)  # deflection samples from the onset, one per physics step
    assert np.array_equal(windowed["deflection_deg"][:opens], plain["deflection_deg"][:opens])
    assert not np.allclose(windowed["deflection_deg"][opens + 20 :], plain["deflection_deg"][opens + 20 :])
