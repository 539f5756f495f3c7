"""Deterministic 70/15/15 train/val/test split by head pose (every tilt of a head pose lands in one split).

Splitting by head pose keeps val/test orientations unseen in training. The rule is a hash, not a random draw, so
it is the same on every machine, for every shard, in any order: u = splitmix64(head_index + seed) / 2^64.
"""

from __future__ import annotations

from typing import Any

import numpy as np

SPLITS = ("train", "val", "test")
FRACTIONS = (0.70, 0.15, 0.15)
SEED = 0


def _splitmix64(x: np.ndarray) -> np.ndarray:
    z = x.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    out: np.ndarray = z ^ (z >> np.uint64(31))
    return out


def split_codes(head_index: np.ndarray, seed: int = SEED) -> np.ndarray:
    """0 train, 1 val, 2 test for each head index."""
    with np.errstate(over="ignore"):
        u = _splitmix64(np.asarray(head_index, dtype=np.uint64) + np.uint64(seed)) / float(2**64)
    edges = np.cumsum(FRACTIONS)[:-1]
    codes: np.ndarray = np.searchsorted(edges, u, side="right").astype(np.int8)
    return codes


def describe(seed: int = SEED) -> dict[str, Any]:
    return {
        "by": "head_pose",
        "names": list(SPLITS),
        "fractions": list(FRACTIONS),
        "seed": seed,
        "rule": "u = splitmix64(head_index + seed) / 2**64; train if u < 0.70, val if u < 0.85, else test",
    }
