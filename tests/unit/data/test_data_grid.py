"""Pose grids: documented sizes, the shard partition, pose ordering, serialisation and `parse_grid` input checks."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from neckhead.data.grid import GRIDS, Axis, GridError, GridSpec, parse_grid

CUSTOM = GridSpec("custom", Axis(-20, 20, 5), Axis(-10, 30, 10), Axis(-5, 5, 5), Axis(0, 0, 1), 7)  # 9*5 heads, 3 tilts


@pytest.mark.parametrize(
    ("name", "n_head", "n_tilts", "n_poses", "n_shards"),
    [
        ("paper", 101 * 101, 11 * 11, 1_234_321, 301),
        ("small", 41 * 41, 11 * 11, 203_401, 50),
        ("tiny", 11 * 11, 3 * 3, 1_089, 11),
    ],
)
def test_named_grid_has_documented_size(name: str, n_head: int, n_tilts: int, n_poses: int, n_shards: int) -> None:
    grid = GRIDS[name]
    assert grid.name == name
    assert grid.n_head == n_head
    assert grid.n_tilts == n_tilts
    assert grid.n_poses == n_poses
    assert len(grid.shards()) == n_shards


@pytest.mark.parametrize("grid", [*GRIDS.values(), CUSTOM], ids=[*GRIDS, "custom"])
def test_shards_partition_head_poses_contiguously_without_gaps_or_overlaps(grid: GridSpec) -> None:
    plans = grid.shards()
    assert [p.shard_id for p in plans] == list(range(len(plans)))
    assert plans[0].head_start == 0
    assert plans[-1].head_stop == grid.n_head
    for before, after in itertools.pairwise(plans):
        assert after.head_start == before.head_stop
    assert all(0 < p.head_stop - p.head_start <= grid.shard_head_poses for p in plans)
    assert all(p.n_tilts == grid.n_tilts for p in plans)
    assert sum(p.poses for p in plans) == grid.n_poses


def test_last_shard_holds_the_remainder_of_head_poses() -> None:
    plans = CUSTOM.shards()  # 45 head poses in shards of 7
    assert [p.head_stop - p.head_start for p in plans] == [7, 7, 7, 7, 7, 7, 3]
    assert plans[-1].poses == 3 * CUSTOM.n_tilts


def test_shard_names_are_zero_padded_ids() -> None:
    plans = GRIDS["paper"].shards()
    assert plans[0].name == "shard-000000"
    assert plans[300].name == "shard-000300"


def test_shard_lookup_by_id_matches_the_plan_list() -> None:
    grid = GRIDS["tiny"]
    assert [grid.shard(i) for i in range(11)] == grid.shards()


@pytest.mark.parametrize("shard_id", [-1, 11, 1000])
def test_shard_lookup_out_of_range_raises_grid_error(shard_id: int) -> None:
    with pytest.raises(GridError, match=r"shards 0\.\.10"):
        GRIDS["tiny"].shard(shard_id)


def test_first_head_index_is_yaw_minus_50_pitch_minus_50() -> None:
    yaw, pitch = GRIDS["paper"].head_angles_rad(0)
    assert float(yaw) == pytest.approx(math.radians(-50))
    assert float(pitch) == pytest.approx(math.radians(-50))


def test_head_index_one_advances_yaw_by_one_degree_in_paper_grid() -> None:
    yaw, pitch = GRIDS["paper"].head_angles_rad(1)
    assert float(yaw) == pytest.approx(math.radians(-49))
    assert float(pitch) == pytest.approx(math.radians(-50))


def test_head_index_ordering_is_pitch_major() -> None:
    grid = GRIDS["paper"]
    yaw, pitch = grid.head_angles_rad(np.array([100, 101, grid.n_head - 1]))
    np.testing.assert_allclose(np.degrees(yaw), [50, -50, 50])
    np.testing.assert_allclose(np.degrees(pitch), [-50, -49, 50])


def test_head_indices_enumerate_every_yaw_pitch_pair_once() -> None:
    grid = GRIDS["tiny"]
    yaw, pitch = grid.head_angles_rad(np.arange(grid.n_head))
    pairs = {(round(float(y), 9), round(float(p), 9)) for y, p in zip(np.degrees(yaw), np.degrees(pitch), strict=True)}
    expected = {(float(y), float(p)) for y in range(-50, 51, 10) for p in range(-50, 51, 10)}
    assert pairs == expected


def test_tilts_are_shoulder_pitch_major() -> None:
    tilts = np.degrees(GRIDS["tiny"].tilts_rad())
    expected = [(sp, sr) for sp in (-25, 0, 25) for sr in (-25, 0, 25)]
    np.testing.assert_allclose(tilts, expected, atol=1e-12)


def test_tilts_array_has_one_row_per_tilt() -> None:
    assert GRIDS["paper"].tilts_rad().shape == (121, 2)


@pytest.mark.parametrize("grid", [*GRIDS.values(), CUSTOM], ids=[*GRIDS, "custom"])
def test_to_dict_from_dict_round_trips_through_json(grid: GridSpec) -> None:
    assert GridSpec.from_dict(json.loads(json.dumps(grid.to_dict()))) == grid


def test_to_dict_reports_derived_counts() -> None:
    d = GRIDS["paper"].to_dict()
    assert (d["n_poses"], d["n_head_poses"], d["n_tilts"], d["n_shards"]) == (1_234_321, 10_201, 121, 301)
    assert d["yaw"] == {"start_deg": -50.0, "stop_deg": 50.0, "step_deg": 1.0}


def test_from_dict_with_missing_axis_raises_grid_error() -> None:
    d = GRIDS["tiny"].to_dict()
    del d["pitch"]
    with pytest.raises(GridError, match="invalid grid record"):
        GridSpec.from_dict(d)


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_parse_grid_returns_the_named_grid(name: str) -> None:
    assert parse_grid(name) is GRIDS[name]


def test_parse_grid_inline_spec_sets_axes_and_shard_size() -> None:
    grid = parse_grid("head=-30:30:5,shoulders=-20:20:10,shard=20")
    assert grid.name == "custom"
    assert (grid.yaw.count, grid.pitch.count) == (13, 13)
    assert (grid.shoulder_pitch.count, grid.shoulder_roll.count) == (5, 5)
    assert grid.shard_head_poses == 20
    assert (grid.n_head, grid.n_tilts, grid.n_poses) == (169, 25, 4225)
    assert len(grid.shards()) == 9


def test_parse_grid_inline_unset_axes_default_to_the_paper_grid() -> None:
    grid = parse_grid("yaw=-10:10:5,shoulder_roll=0:0:1")
    paper = GRIDS["paper"]
    assert grid.yaw == Axis(-10, 10, 5)
    assert grid.shoulder_roll == Axis(0, 0, 1)
    assert grid.pitch == paper.pitch
    assert grid.shoulder_pitch == paper.shoulder_pitch
    assert grid.shard_head_poses == paper.shard_head_poses


def test_parse_grid_reads_a_json_grid_file(tmp_path: Path) -> None:
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(CUSTOM.to_dict()))
    assert parse_grid(str(path)) == CUSTOM


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("huge", r"unknown grid 'huge'; choose paper, small, tiny"),
        ("head=-30:30:0", "step must be positive"),
        ("head=-30:30:-5", "step must be positive"),
        ("head=30:-30:5", "below its start"),
        ("head=-30:30:7", "not a whole number of steps"),
        ("head=nan:30:5", "must be finite"),
        ("yaw=-95:95:5", "yaw axis -95:95:5 leaves ±90°"),
        ("pitch=0:91:1", "pitch axis 0:91:1 leaves ±90°"),
        ("shoulders=-50:50:10", "shoulder_pitch axis -50:50:10 leaves ±45°"),
        ("shoulder_roll=0:46:1", "shoulder_roll axis 0:46:1 leaves ±45°"),
        ("neck=-30:30:5", "bad grid item 'neck=-30:30:5'; keys: head, pitch"),
        ("head=-30:30:5,shard", "bad grid item 'shard'"),
        ("head=a:b:c", "head: could not convert"),
        ("head=-30:30", "head must be start:stop:step"),
        ("shard=0", "at least one head pose, got 0"),
        ("shard=-3", "at least one head pose"),
        ("shard=many", "shard must be an integer, got 'many'"),
        ("head=-90:90:0.01", "more than the 100,000,000 limit"),
    ],
)
def test_parse_grid_rejects_bad_input_with_a_helpful_message(text: str, message: str) -> None:
    with pytest.raises(GridError, match=message):
        parse_grid(text)


def test_parse_grid_missing_json_file_raises_grid_error(tmp_path: Path) -> None:
    with pytest.raises(GridError, match="grid file not found"):
        parse_grid(str(tmp_path / "nope.json"))


def test_parse_grid_malformed_json_file_raises_grid_error(tmp_path: Path) -> None:
    path = tmp_path / "grid.json"
    path.write_text('{"name": "broken",')
    with pytest.raises(GridError, match="is not JSON"):
        parse_grid(str(path))


def test_parse_grid_json_file_without_a_grid_record_raises_grid_error(tmp_path: Path) -> None:
    path = tmp_path / "grid.json"
    path.write_text('{"name": "incomplete"}')
    with pytest.raises(GridError, match="invalid grid record"):
        parse_grid(str(path))


def test_parse_grid_json_file_with_out_of_range_axis_raises_grid_error(tmp_path: Path) -> None:
    d = GRIDS["tiny"].to_dict()
    d["yaw"]["stop_deg"] = 120.0
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(d))
    with pytest.raises(GridError, match="leaves ±90°"):
        parse_grid(str(path))


def test_parse_grid_json_file_with_non_integer_shard_size_raises_grid_error(tmp_path: Path) -> None:
    d = GRIDS["tiny"].to_dict()
    d["shard_head_poses"] = "eleven"
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(d))
    with pytest.raises(GridError):
        parse_grid(str(path))


# --- load axes (issue 15: the effective-gravity magnitude) ---------------------------------------------------


def test_grids_without_a_load_axis_keep_their_record_and_sample_count() -> None:
    for grid in GRIDS.values():
        assert "gravity_g" not in grid.to_dict() and grid.gravity_g == (1.0,)
        assert grid.n_conditions == grid.n_tilts and grid.n_poses == grid.n_head * grid.n_tilts
        assert GridSpec.from_dict(grid.to_dict()) == grid


def test_a_gravity_axis_multiplies_the_conditions_and_round_trips() -> None:
    grid = parse_grid("head=-50:50:10,shoulders=-25:25:25,shard=11,gravity_g=0.6:1.4:0.2")
    assert grid.gravity_g == (0.6, 0.8, 1.0, 1.2, 1.4)
    assert grid.n_conditions == 9 * 5 and grid.n_poses == 121 * 45 and grid.shards()[0].poses == 11 * 45
    assert grid.to_dict()["gravity_g"] == [0.6, 0.8, 1.0, 1.2, 1.4]
    assert GridSpec.from_dict(json.loads(json.dumps(grid.to_dict()))) == grid
    tilt, loads = grid.conditions()
    assert list(tilt[:10]) == [0, 1, 2, 3, 4, 5, 6, 7, 8, 0] and list(loads[[0, 8, 9, 44], 0]) == [0.6, 0.6, 0.8, 1.4]


@pytest.mark.parametrize(
    ("values", "message"),
    [((), "at least one"), ((1.0, 0.8), "increase"), ((0.1, 1.0), r"\[0.2, 2\]"), ((float("nan"),), "finite")],
)
def test_bad_gravity_values_are_refused_naming_the_axis(values: tuple[float, ...], message: str) -> None:
    record = {**GRIDS["tiny"].to_dict(), "gravity_g": list(values)}
    with pytest.raises(GridError, match=rf"gravity_g.*{message}|{message}.*gravity_g"):
        GridSpec.from_dict(record)
