"""The tone axis through the data path: a grid without it is unchanged, the farm solves every tone (tone 0 = today's
samples bit-for-bit), the samples carry the tone, and pairs share it and carry it as their last (75th) input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from neckhead.bench.tiny_model import tiny_dataset
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.statics import StaticOptimizer
from neckhead.data import Dataset
from neckhead.data.grid import GRIDS, GridError, GridSpec, parse_grid
from neckhead.data.pairs import TONE_COLUMN, PairSampler, PairSpec, PoseTable, input_columns, n_inputs
from neckhead.datagen.core import compute_shard

TONE_GRID = "head=-50:50:25,shoulders=-25:25:25,shard=5,tone=0:1:0.5"


@pytest.fixture(scope="module")
def model() -> NeckModel:
    return builtin_model()


def test_every_named_grid_has_no_tone_axis_and_keeps_its_record() -> None:
    for grid in GRIDS.values():
        assert grid.tone == (0.0,) and "tone" not in grid.to_dict()


def test_a_tone_axis_parses_inline_round_trips_and_refuses_tones_outside_zero_to_one() -> None:
    grid = parse_grid(TONE_GRID)
    assert grid.tone == (0.0, 0.5, 1.0) and grid.n_conditions == 9 * 3
    assert grid.to_dict()["tone"] == [0.0, 0.5, 1.0]
    assert GridSpec.from_dict(grid.to_dict()) == grid
    with pytest.raises(GridError, match="tone"):
        replace(GRIDS["tiny"], tone=(0.0, 1.5))


def test_the_farm_solves_every_tone_and_tone_zero_is_todays_samples_bit_for_bit(model: NeckModel) -> None:
    grid = parse_grid(TONE_GRID)
    records = compute_shard(StaticOptimizer(model), grid, grid.shard(2))
    assert records.dtype.names is not None and records.dtype.names[-1] == "tone"
    assert list(records["sample"]) == list(range(10 * 27, 15 * 27))
    plain_grid = replace(grid, tone=(0.0,))
    plain = compute_shard(StaticOptimizer(model), plain_grid, plain_grid.shard(2))
    zero = records[records["tone"] == 0.0]
    assert np.array_equal(zero["tilt_index"], plain["tilt_index"]) and np.array_equal(zero["status"], plain["status"])
    assert np.array_equal(zero["activations"], plain["activations"], equal_nan=True)
    feasible = records["status"] == 0
    means = [records["activations"][feasible & (records["tone"] == t)].mean() for t in grid.tone]
    assert means[0] < means[1] < means[2]
    assert np.max(records["residual_nm"][feasible]) < 1e-6


@pytest.fixture(scope="module")
def tone_table(tmp_path_factory: pytest.TempPathFactory) -> PoseTable:
    grid = parse_grid("head=-50:50:10,shoulders=-25:25:25,shard=11,tone=0:1:1")
    return PoseTable.from_dataset(Dataset(str(tiny_dataset(tmp_path_factory.mktemp("tone-data"), grid))), None)


def test_pairs_share_their_tone_and_carry_it_as_the_last_input(tone_table: PoseTable) -> None:
    assert tone_table.has_tone and tone_table.n_tilts == 9 * 2
    s = PairSampler(tone_table, PairSpec("activations"))
    assert s.n_inputs == 75 and s.input_columns()[-1] == TONE_COLUMN
    i, j = s.sample_indices(3_000, np.random.default_rng(5))
    assert np.array_equal(tone_table.loads["tone"][i], tone_table.loads["tone"][j])
    x, _ = s.make_inputs(i, j)
    assert x.shape == (3_000, 75) and np.array_equal(x[:, -1], tone_table.loads["tone"][i].astype(np.float32))
    assert np.array_equal(x[:, 2:74], tone_table.activations[i])
    assert set(np.unique(x[:, -1])) == {0.0, 1.0}
    for variant, width in (("state", 8), ("target", 4)):
        vs = PairSampler(tone_table, PairSpec(variant))  # type: ignore[arg-type]
        assert vs.make_inputs(i[:10], j[:10])[0].shape == (10, width) and vs.input_columns()[-1] == TONE_COLUMN


def test_a_dataset_without_the_tone_axis_keeps_74_inputs() -> None:
    names = [f"m{k}" for k in range(72)]
    assert len(input_columns("activations", names)) == n_inputs("activations") == 74
    assert input_columns("activations", names, tone=True)[-1] == TONE_COLUMN
    assert n_inputs("activations", tone=True) == 75
