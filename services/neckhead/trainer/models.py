"""The networks: the paper's stacked denoising autoencoder and the baselines, all mapping inputs to 72 activations.

Every model carries its input normalization (mean/std of the training inputs) as buffers, so the exported ONNX
takes inputs in their natural units (radians, activations) and outputs activations in (0, 1).
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from neckhead.trainer.config import TrainConfig


def _act(name: str) -> nn.Module:
    return nn.Sigmoid() if name == "sigmoid" else nn.SiLU()


class Normalize(nn.Module):
    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, n: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("std", torch.ones(n))

    def set_stats(self, x: torch.Tensor) -> None:
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0).clamp_min(1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = (x - self.mean) / self.std
        return out


class ActivationNet(nn.Module):
    """normalize -> hidden layers (Linear + activation) -> Linear -> sigmoid (activations in (0, 1))."""

    def __init__(self, n_in: int, n_out: int, hidden: tuple[int, ...], activation: str) -> None:
        super().__init__()
        self.normalize = Normalize(n_in)
        sizes = (n_in, *hidden)
        self.layers: list[nn.Linear] = [nn.Linear(a, b) for a, b in itertools.pairwise(sizes)]
        self.hidden = nn.ModuleList(self.layers)
        self.activation = _act(activation)
        self.out = nn.Linear(sizes[-1], n_out)
        for layer in [*self.layers, self.out]:  # Glorot-uniform init (paper §3)
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)

    def encode(self, x: torch.Tensor, depth: int) -> torch.Tensor:
        """The representation after the first `depth` hidden layers (the input of DAE layer `depth`)."""
        h: torch.Tensor = self.normalize(x)
        for layer in self.layers[:depth]:
            h = self.activation(layer(h))
        return h

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = torch.sigmoid(self.out(self.encode(x, len(self.layers))))
        return out


class TiedDAE(nn.Module):
    """One denoising autoencoder stage with tied weights: encode with W, decode with W^T (paper §3).

    The first stage reconstructs normalized real-valued inputs (linear decoder); deeper stages reconstruct sigmoid
    codes in (0, 1) (sigmoid decoder). Masking noise zeroes a fraction of the inputs.
    """

    def __init__(self, encoder: nn.Linear, activation: nn.Module, sigmoid_decoder: bool, noise: float) -> None:
        super().__init__()
        self.encoder = encoder
        self.activation = activation
        self.decoder_bias = nn.Parameter(torch.zeros(encoder.in_features))
        self.sigmoid_decoder = sigmoid_decoder
        self.noise = noise

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        corrupted = x * (torch.rand_like(x) >= self.noise) if self.training and self.noise > 0 else x
        code = self.activation(self.encoder(corrupted))
        recon = nn.functional.linear(code, self.encoder.weight.t(), self.decoder_bias)
        out: torch.Tensor = torch.sigmoid(recon) if self.sigmoid_decoder else recon
        return out


def build_model(cfg: TrainConfig, n_in: int, n_out: int) -> ActivationNet:
    return ActivationNet(n_in, n_out, cfg.hidden, cfg.activation)


def dae_stage(model: ActivationNet, layer: int, noise: float) -> TiedDAE:
    return TiedDAE(
        model.layers[layer],
        model.activation,
        sigmoid_decoder=layer > 0 and isinstance(model.activation, nn.Sigmoid),
        noise=noise,
    )
