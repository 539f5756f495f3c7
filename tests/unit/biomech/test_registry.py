"""The model registry: every registered model loads; unknown names are refused."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import ModelError, NeckModel, load_mjcf
from neckhead.biomech.registry import (
    DEFAULT_RANGE,
    REGISTRY,
    CoreSettings,
    ModelRange,
    load_registered,
    model_range,
    neck6d_path,
    registered_for,
)


def test_registry_holds_the_builtin_and_the_reference_model() -> None:
    assert {"neck72", "neck6d"} <= set(REGISTRY)
    assert all(name == entry.name for name, entry in REGISTRY.items())


def test_registered_model_loads_with_its_registered_bodies(registered_model: NeckModel) -> None:
    entry = REGISTRY[registered_model.name]
    mj = registered_model.mj
    assert mj.body(registered_model.head_body_id).name == entry.head_body
    assert mj.body(registered_model.base_body_id).name == entry.base_body
    assert mj.body_mocapid[registered_model.base_body_id] >= 0


def test_registered_model_has_muscles_and_a_neck_chain(registered_model: NeckModel) -> None:
    assert registered_model.n_muscles == 72
    assert len(registered_model.neck_dofs) > 0
    assert 0 < len(registered_model.independent_qadr) <= len(registered_model.chain_qadr)


def test_registered_model_steps_without_nan(registered_model: NeckModel) -> None:
    mj = registered_model.mj
    data = mujoco.MjData(mj)
    registered_model.set_shoulder_tilt(data, 0.0, 0.0)
    data.ctrl[registered_model.muscle_ids] = 0.1
    mujoco.mj_step(mj, data, nstep=50)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_unknown_registered_name_raises_listing_the_registry() -> None:
    with pytest.raises(ModelError, match="nope") as err:
        load_registered("nope")
    assert all(name in str(err.value) for name in REGISTRY)


def test_core_settings_read_the_neck6d_path_from_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert CoreSettings.from_env({"NECKHEAD_NECK6D_MJCF": str(tmp_path / "n.xml")}).neck6d_mjcf == tmp_path / "n.xml"
    assert CoreSettings.from_env({}).neck6d_mjcf is None
    assert CoreSettings.from_env({"NECKHEAD_NECK6D_MJCF": ""}).neck6d_mjcf is None
    assert neck6d_path(CoreSettings(tmp_path / "x.xml")) == tmp_path / "x.xml"
    assert neck6d_path(CoreSettings()).parts[-4:] == ("shared", "reference-models", "neck6d", "neck6d.xml")
    monkeypatch.setenv("NECKHEAD_NECK6D_MJCF", str(tmp_path / "env.xml"))
    assert neck6d_path() == tmp_path / "env.xml"  # read when asked, as before


def test_a_loaded_model_finds_its_registry_entry_and_range(registered_model: NeckModel) -> None:
    entry = registered_for(registered_model)
    assert entry is not None and entry.name == registered_model.name
    assert model_range(registered_model) == entry.range


def test_a_model_loaded_from_its_file_finds_its_entry(neck6d: NeckModel) -> None:
    again = load_mjcf(neck6d_path(), "skull", "spine")
    assert registered_for(again) is REGISTRY["neck6d"]
    assert model_range(again).head_deg < DEFAULT_RANGE.head_deg


def test_an_unregistered_file_gets_the_papers_range(neck72: NeckModel, tmp_path: Path) -> None:
    path = tmp_path / "mine.xml"
    path.write_text(neck72.xml)
    mine = load_mjcf(path, "skull", "thorax")
    assert registered_for(mine) is None and model_range(mine) == DEFAULT_RANGE


@pytest.mark.parametrize(
    "kwargs",
    [{"head_deg": 0.0}, {"head_deg": 95.0}, {"shoulders_deg": 50.0}, {"scenario_factor": 0.0}, {"scenario_factor": 2}],
)
def test_a_model_range_outside_what_the_pipeline_can_use_is_refused(kwargs: dict[str, float]) -> None:
    fields = {"head_deg": 25.0, "shoulders_deg": 15.0, "grid": "tiny", "scenario_factor": 0.5, **kwargs}
    with pytest.raises(ModelError, match="model range"):
        ModelRange(**fields)  # type: ignore[arg-type]
