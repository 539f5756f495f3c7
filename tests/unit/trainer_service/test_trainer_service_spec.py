"""The torch-free config check of a run request mirrors TrainConfig: the same fields, the same verdicts."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from neckhead.trainer.config import ConfigError, preset_config
from neckhead.trainer_service.settings import TrainServiceSettings
from neckhead.trainer_service.spec import RunSpecError, TrainConfigFields, check_config, check_run_id


def test_the_mirror_has_exactly_train_configs_fields() -> None:
    from neckhead.trainer.config import TrainConfig

    assert set(TrainConfigFields.model_fields) == {f.name for f in dataclasses.fields(TrainConfig)}


CASES: list[dict[str, Any]] = [
    {},
    {"arch": "shallow"},
    {"arch": "mlp", "finetune_lr": 1e-3},
    {"batch_size": 0},
    {"pairs_per_epoch": -1},
    {"masking_noise": 1.0},
    {"masking_noise": 0.5},
    {"max_error_deg": 0},
    {"max_error_deg": 181},
    {"arch": "mlp", "pretrain": True},
    {"arch": "sda", "pretrain": False},
    {"hidden": []},
    {"hidden": [0, 4]},
    {"hidden": [8, 8]},
    {"pretrain_lr": 0},
    {"val_pairs": 0},
    {"test_pairs": 5},
    {"preset": "paper"},
]


@pytest.mark.parametrize("fields", CASES)
def test_the_mirror_and_train_config_agree(fields: dict[str, Any]) -> None:
    arch, preset = fields.get("arch", "sda"), fields.get("preset", "fast")
    rest = {k: (tuple(v) if k == "hidden" else v) for k, v in fields.items() if k not in ("arch", "preset")}
    try:
        preset_config(arch, preset, **rest)
        accepted = True
    except ConfigError:
        accepted = False
    try:
        request = check_config(fields)
        mirror = True
    except RunSpecError:
        mirror = False
    assert mirror == accepted, fields
    if accepted:  # what the worker expands gives the config `neckhead train` builds
        rest = {k: (tuple(v) if k == "hidden" else v) for k, v in request.items() if k not in ("arch", "preset")}
        assert preset_config(request["arch"], request["preset"], **rest) == preset_config(
            arch,
            preset,
            **{k: (tuple(v) if k == "hidden" else v) for k, v in fields.items() if k not in ("arch", "preset")},
        )


def test_a_full_config_round_trips() -> None:
    cfg = preset_config("sda", "fast", hidden=(16, 16), batch_size=128)
    request = check_config(cfg.to_dict())
    rest = {k: (tuple(v) if k == "hidden" else v) for k, v in request.items() if k not in ("arch", "preset")}
    assert preset_config(request["arch"], request["preset"], **rest) == cfg


def test_bad_fields_are_named() -> None:
    with pytest.raises(RunSpecError, match=r"config\.nope") as info:
        check_config({"nope": 1})
    assert info.value.field == "config.nope"
    with pytest.raises(RunSpecError, match="invalid run id"):
        check_run_id("../x")


def test_the_visibility_timeout_must_exceed_the_hard_limit() -> None:
    with pytest.raises(ValueError, match="must exceed"):
        TrainServiceSettings(train_soft_time_limit_s=10, train_time_limit_s=20, train_visibility_timeout_s=20)
    with pytest.raises(ValueError, match="below"):
        TrainServiceSettings(train_soft_time_limit_s=20, train_time_limit_s=20)
    s = TrainServiceSettings(broker_url="redis://h:1/0")
    _, _, options = s.broker_options()
    assert options["visibility_timeout"] > s.train_time_limit_s > s.train_soft_time_limit_s >= 20 * 60
    assert options["unacked_key"] != "unacked"  # its own: datagen workers never restore a run still training


def test_the_aggregation_mirror_has_exactly_aggregate_settings_fields_but_the_loop() -> None:
    from neckhead.control.aggregate import AggregateSettings
    from neckhead.trainer_service.spec import AggregateFields

    ours = set(AggregateFields.model_fields) - {"model"}
    assert ours == {f.name for f in dataclasses.fields(AggregateSettings)} - {"loop"}


def test_aggregation_defaults_are_aggregate_settings_defaults() -> None:
    from neckhead.control.aggregate import AggregateSettings
    from neckhead.trainer_service.spec import check_aggregate

    fields = check_aggregate({})
    assert fields.pop("model") is None
    assert AggregateSettings(**fields) == AggregateSettings()


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"rounds": 0}, "aggregate.rounds"),
        ({"scenario_duration_s": 700}, "aggregate.scenario_duration_s"),
        ({"scenarios_per_round": 999, "heldout_scenarios": 5}, "aggregate"),
        ({"lr": 1.5}, "aggregate.lr"),
        ({"model": {"mjcf": "m.xml"}}, "aggregate.model.head_body"),
        ({"round": 2}, "aggregate.round"),
    ],
)
def test_bad_aggregation_fields_are_named(fields: dict[str, Any], named: str) -> None:
    from neckhead.trainer_service.spec import check_aggregate

    with pytest.raises(RunSpecError) as info:
        check_aggregate(fields)
    assert info.value.field == named


@pytest.mark.parametrize(("field", "what"), [("config", "TrainConfig fields"), ("aggregate", "aggregation settings")])
def test_a_config_or_aggregation_that_is_not_an_object_is_refused_by_its_name(field: str, what: str) -> None:
    from neckhead.trainer_service.spec import check_aggregate

    check = check_config if field == "config" else check_aggregate
    with pytest.raises(RunSpecError, match=f"must be an object of {what}") as info:
        check(["rounds", 2])
    assert info.value.field == field
