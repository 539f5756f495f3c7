"""Training configs: the paper preset is the paper's schedule; bad values are refused."""

from __future__ import annotations

import pytest

from neckhead.trainer.config import ConfigError, TrainConfig, preset_config


def test_paper_preset_is_the_papers_schedule() -> None:
    cfg = preset_config("sda", "paper")
    assert cfg.hidden == (400, 400, 400, 400, 400) and cfg.activation == "sigmoid"
    assert (cfg.optimizer, cfg.pretrain_lr, cfg.finetune_lr, cfg.batch_size) == ("sgd", 0.1, 0.1, 32)
    assert cfg.pretrain_epochs_per_layer == 300 and cfg.masking_noise == 0.1
    assert cfg.early_stop_rel_improvement == 5e-5 and cfg.pretrain


def test_fast_preset_caps_training_time_under_twenty_minutes() -> None:
    cfg = preset_config("sda", "fast")
    assert 0 < cfg.time_cap_s < 20 * 60
    assert cfg.pretrain and cfg.optimizer == "adam"


@pytest.mark.parametrize(
    ("arch", "hidden", "pretrain"), [("shallow", (100, 100), False), ("mlp", None, False), ("state", None, False)]
)
def test_baselines_are_not_pretrained(arch: str, hidden: tuple[int, ...] | None, pretrain: bool) -> None:
    cfg = preset_config(arch, "fast")  # type: ignore[arg-type]
    assert cfg.pretrain is pretrain
    if hidden is not None:
        assert cfg.hidden == hidden


def test_config_round_trips_through_a_dict() -> None:
    cfg = preset_config("state", "fast", seed=7)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize(
    "overrides",
    [
        {"arch": "cnn"},
        {"preset": "slow"},
        {"hidden": ()},
        {"hidden": (0,)},
        {"batch_size": 0},
        {"finetune_lr": -1.0},
        {"masking_noise": 1.0},
        {"max_error_deg": 0.0},
        {"arch": "mlp", "pretrain": True},
    ],
)
def test_bad_configs_are_refused(overrides: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        TrainConfig(**overrides)  # type: ignore[arg-type]


def test_unknown_arch_or_preset_in_preset_config_is_refused() -> None:
    with pytest.raises(ConfigError, match="unknown arch"):
        preset_config("cnn", "fast")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="unknown preset"):
        preset_config("sda", "slow")  # type: ignore[arg-type]


@pytest.mark.parametrize("arch", ["mlp", "state"])
def test_fast_preset_trains_unpretrained_silu_nets_at_a_stable_learning_rate(arch: str) -> None:
    """At the SdA's 2e-3 the 5 x 400 SiLU nets diverge on the paper dataset (stuck at 0.115 RMSE); 3e-4 learns."""
    assert preset_config(arch, "fast").finetune_lr == pytest.approx(3e-4)  # type: ignore[arg-type]
    assert preset_config("sda", "fast").finetune_lr == pytest.approx(2e-3)
