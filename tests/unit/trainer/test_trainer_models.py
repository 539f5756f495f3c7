"""The networks: shapes, output range, tied weights and masking noise of the denoising autoencoder stages."""

from __future__ import annotations

import math

import torch

from neckhead.trainer.config import preset_config
from neckhead.trainer.models import build_model, dae_stage


def test_sda_maps_74_inputs_to_72_activations_in_the_unit_interval() -> None:
    model = build_model(preset_config("sda", "fast"), 74, 72)
    out = model(torch.randn(16, 74) * 10)
    assert out.shape == (16, 72)
    assert bool(((out > 0) & (out < 1)).all())


def test_weights_start_glorot_uniform() -> None:
    model = build_model(preset_config("sda", "fast"), 74, 72)
    w = model.layers[1].weight.detach()
    bound = math.sqrt(6.0 / (400 + 400))
    assert float(w.abs().max()) <= bound
    assert float(w.abs().max()) > 0.9 * bound


def test_dae_stage_decodes_with_the_transposed_encoder_weights() -> None:
    model = build_model(preset_config("sda", "fast"), 74, 72)
    stage = dae_stage(model, 1, noise=0.0)
    assert stage.encoder is model.layers[1]
    h = torch.rand(8, 400)
    loss = ((stage(h) - h) ** 2).mean()
    loss.backward()
    assert model.layers[1].weight.grad is not None  # the decoder's gradient lands on the shared encoder weight
    params = {id(p) for p in stage.parameters()}
    assert id(model.layers[1].weight) in params and len(params) == 3  # W, encoder bias, decoder bias


def test_masking_noise_zeroes_about_that_fraction_in_training_only() -> None:
    model = build_model(preset_config("sda", "fast"), 74, 72)
    stage = dae_stage(model, 0, noise=0.1)
    seen: list[torch.Tensor] = []
    stage.encoder.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    x = torch.ones(2000, 74)
    stage.train()
    stage(x)
    assert abs(float((seen[-1] == 0).float().mean()) - 0.1) < 0.01
    stage.eval()
    stage(x)
    assert bool((seen[-1] == 1).all())
