"""The frame encoder's tendon paths: every tendon's MuJoCo wrap points, in tendon order, pulleys left out."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.service.stream import ModelLayout, tendon_points


def _one_slice_per_tendon(d: Any, tendon_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference: each tendon's run of wrap slots read on its own (what the encoder did before)."""
    xpos, objs = d.wrap_xpos.reshape(-1, 3), d.wrap_obj.reshape(-1)
    counts = np.zeros(len(tendon_ids), dtype=np.uint32)
    chunks = [np.zeros((0, 3))]
    for k, t in enumerate(tendon_ids):
        adr, num = int(d.ten_wrapadr[t]), int(d.ten_wrapnum[t])
        if num > 0:
            pts = xpos[adr : adr + num][objs[adr : adr + num] != -2]
            counts[k] = len(pts)
            chunks.append(pts)
    return np.concatenate(chunks).astype(np.float32), counts


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> None:
    assert a[0].dtype == b[0].dtype == np.float32 and a[1].dtype == b[1].dtype == np.uint32
    assert a[0].shape == b[0].shape and a[0].tobytes() == b[0].tobytes()
    assert a[1].tolist() == b[1].tolist()


def test_tendon_points_of_the_model_in_many_poses_are_each_tendons_wrap_points(neck72: NeckModel) -> None:
    m, d = neck72.mj, mujoco.MjData(neck72.mj)
    ids = ModelLayout.of(neck72).tendon_ids
    rng = np.random.default_rng(0)
    for _ in range(20):
        d.qpos[:] = m.qpos0 + rng.normal(0.0, 0.05, m.nq)
        mujoco.mj_forward(m, d)
        _same(tendon_points(m, d, ids), _one_slice_per_tendon(d, ids))


@pytest.mark.parametrize("seed", range(6))
def test_tendon_points_leave_out_pulleys_and_skip_empty_tendons_in_any_order(seed: int) -> None:
    """Slots MuJoCo's models here do not have: pulleys (object -2), tendons with no point, gaps between runs."""
    rng = np.random.default_rng(seed)
    nums = rng.integers(-1, 6, 12)
    nums[[0, -1]] = 0  # empty first and last tendons
    adrs, pos = [], 0
    for n in nums:
        adrs.append(pos)
        pos += max(int(n), 0) + int(rng.integers(0, 3))
    d = SimpleNamespace(
        wrap_xpos=rng.normal(size=(pos + 1, 6)),
        wrap_obj=rng.choice(np.array([-2, -1, 0, 4], dtype=np.int32), size=(pos + 1, 2)),
        ten_wrapadr=np.array(adrs, dtype=np.int32),
        ten_wrapnum=nums.astype(np.int32),
    )
    ids = rng.permutation(len(nums))
    got = tendon_points(None, d, ids)
    _same(got, _one_slice_per_tendon(d, ids))
    assert int(got[1].sum()) < int(np.maximum(nums, 0).sum())  # the case had pulleys to leave out


def test_tendon_points_of_no_tendons_are_empty() -> None:
    d = SimpleNamespace(
        wrap_xpos=np.zeros((2, 6)),
        wrap_obj=np.zeros((2, 2), dtype=np.int32),
        ten_wrapadr=np.zeros(0, np.int32),
        ten_wrapnum=np.zeros(0, np.int32),
    )
    points, counts = tendon_points(None, d, np.zeros(0, dtype=np.int64))
    assert points.shape == (0, 3) and points.dtype == np.float32 and counts.shape == (0,)
