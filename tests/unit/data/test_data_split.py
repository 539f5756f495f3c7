"""The train/val/test split: a deterministic 70/15/15 hash of the head-pose index."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.data import split

MASK = (1 << 64) - 1


def reference_code(head_index: int, seed: int = 0) -> int:
    """The documented rule, in plain Python integers: u = splitmix64(head_index + seed) / 2**64."""
    z = (head_index + seed + 0x9E3779B97F4A7C15) & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    z ^= z >> 31
    u = z / 2**64
    return 0 if u < 0.70 else 1 if u < 0.85 else 2


def test_codes_are_only_train_val_or_test() -> None:
    codes = split.split_codes(np.arange(100_000))
    assert set(np.unique(codes).tolist()) == {0, 1, 2}
    assert codes.dtype == np.int8


def test_codes_follow_the_documented_splitmix64_rule() -> None:
    heads = [*range(200), 10_200, 1_234_567, 2**31 - 1]
    assert split.split_codes(np.array(heads)).tolist() == [reference_code(h) for h in heads]


def test_split_is_deterministic_across_calls() -> None:
    heads = np.arange(50_000)
    np.testing.assert_array_equal(split.split_codes(heads), split.split_codes(heads.copy()))


def test_fractions_are_close_to_70_15_15() -> None:
    codes = split.split_codes(np.arange(100_000))
    fractions = np.bincount(codes, minlength=3) / len(codes)
    np.testing.assert_allclose(fractions, [0.70, 0.15, 0.15], atol=0.01)


def test_a_head_index_maps_to_the_same_split_in_any_array() -> None:
    heads = np.arange(5_000)
    full = split.split_codes(heads)
    rng = np.random.default_rng(0)
    subset = rng.choice(heads, size=700, replace=False)
    np.testing.assert_array_equal(split.split_codes(subset), full[subset])
    np.testing.assert_array_equal(split.split_codes(heads[::-1]), full[::-1])
    np.testing.assert_array_equal(split.split_codes(heads.astype(np.int32)), full)
    assert [int(split.split_codes(np.array([h]))[0]) for h in range(50)] == full[:50].tolist()


def test_every_tilt_of_a_head_pose_lands_in_the_same_split() -> None:
    heads = np.repeat(np.arange(300), 9)  # a shard's head_index column: each head pose at 9 tilts
    codes = split.split_codes(heads).reshape(300, 9)
    assert (codes == codes[:, :1]).all()


def test_seed_offsets_the_head_index() -> None:
    heads = np.arange(1_000)
    np.testing.assert_array_equal(split.split_codes(heads, seed=5), split.split_codes(heads + 5))


def test_a_different_seed_gives_a_different_assignment() -> None:
    heads = np.arange(10_000)
    changed = np.mean(split.split_codes(heads, seed=1234567) != split.split_codes(heads))
    assert changed > 0.3


@pytest.mark.parametrize("seed", [0, 42])
def test_describe_states_the_rule_and_constants(seed: int) -> None:
    d = split.describe(seed)
    assert d["by"] == "head_pose"
    assert d["names"] == ["train", "val", "test"]
    assert d["fractions"] == [0.70, 0.15, 0.15]
    assert d["seed"] == seed
    assert "splitmix64" in d["rule"]
