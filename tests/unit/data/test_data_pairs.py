"""Training pairs on a real `tiny` dataset: same-tilt sampling, the angular bound, each input variant's
conventions (cross-checked against the biomech model's own rotations), determinism, splits and validation."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from neckhead.biomech.frames import base_rotations, head_quat
from neckhead.data import Dataset
from neckhead.data.pairs import (
    FIELDS,
    INPUT_NAMES,
    PairSampler,
    PairSpec,
    PoseTable,
    input_columns,
    n_inputs,
)

E_X = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def dataset(tiny_dataset: Path) -> Dataset:
    return Dataset(str(tiny_dataset))


@pytest.fixture(scope="module")
def table(dataset: Dataset) -> PoseTable:
    return PoseTable.from_dataset(dataset, None)


def sampler(table: PoseTable, inputs: str = "activations", max_error_deg: float = 40.0) -> PairSampler:
    return PairSampler(table, PairSpec(inputs=inputs, max_error_deg=max_error_deg))  # type: ignore[arg-type]


def rel_matrix(yaw: float, pitch: float) -> np.ndarray:
    """R_rel of a head pose, from the IK's own quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, head_quat(yaw, pitch))
    return mat.reshape(3, 3)


def angle_deg(table: PoseTable, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Angle between the head directions of rows i and j, computed with the IK's rotations."""
    out = []
    for a, b in zip(i, j, strict=True):
        da = rel_matrix(table.yaw_rad[a], table.pitch_rad[a]) @ E_X
        db = rel_matrix(table.yaw_rad[b], table.pitch_rad[b]) @ E_X
        out.append(math.degrees(math.acos(min(1.0, max(-1.0, float(da @ db))))))
    return np.array(out)


def row(table: PoseTable, yaw_deg: float, pitch_deg: float, tilt: int) -> int:
    hits = np.flatnonzero(
        np.isclose(table.yaw_rad, math.radians(yaw_deg))
        & np.isclose(table.pitch_rad, math.radians(pitch_deg))
        & (table.tilt_index == tilt)
    )
    assert len(hits) == 1, f"no unique feasible pose yaw={yaw_deg} pitch={pitch_deg} tilt={tilt}"
    return int(hits[0])


@pytest.mark.parametrize(("inputs", "width"), [("activations", 74), ("state", 7), ("target", 3)])
def test_each_variant_gives_float32_inputs_of_its_width_and_72_targets(
    table: PoseTable, inputs: str, width: int
) -> None:
    x, y = sampler(table, inputs).sample(257, np.random.default_rng(0))
    assert x.shape == (257, width) and x.dtype == np.float32
    assert y.shape == (257, 72) and y.dtype == np.float32
    assert n_inputs(inputs) == width  # type: ignore[arg-type]
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(y))


def test_input_columns_name_every_column_with_the_muscles_for_activations(dataset: Dataset) -> None:
    names = dataset.muscle_names
    cols = input_columns("activations", names)
    assert cols[:2] == ["ego_yaw_error_rad", "ego_pitch_error_rad"]
    assert cols[2:] == [f"act_i:{name}" for name in names]
    assert len(cols) == n_inputs("activations")
    assert input_columns("state", names) == INPUT_NAMES["state"] and len(INPUT_NAMES["state"]) == 7
    assert input_columns("target", names) == INPUT_NAMES["target"] and len(INPUT_NAMES["target"]) == 3
    assert len(set(cols)) == len(cols)


def test_sampled_pairs_share_their_tilt(table: PoseTable) -> None:
    i, j = sampler(table, max_error_deg=180.0).sample_indices(2000, np.random.default_rng(1))
    assert np.array_equal(table.tilt_index[i], table.tilt_index[j])
    assert np.array_equal(table.shoulder_pitch_rad[i], table.shoulder_pitch_rad[j])
    assert len(np.unique(table.tilt_index[i])) == 9  # every tilt is drawn
    assert np.any(i != j)


def test_every_pair_lies_within_the_angular_bound(table: PoseTable) -> None:
    i, j = sampler(table, max_error_deg=40.0).sample_indices(600, np.random.default_rng(2))
    angles = angle_deg(table, i, j)
    assert angles.max() <= 40.0 + 1e-9
    # the grid spans far more than 40°, so the bound is doing the work
    everything = angle_deg(table, *sampler(table, max_error_deg=180.0).sample_indices(600, np.random.default_rng(2)))
    assert everything.max() > 60.0


def test_a_small_bound_still_yields_pairs_close_to_it(table: PoseTable) -> None:
    # the tiny grid's steps are 10°: within 15° lie the neighbours (≤ 10°) and the diagonals (~14°)
    i, j = sampler(table, max_error_deg=15.0).sample_indices(800, np.random.default_rng(3))
    angles = angle_deg(table, i, j)
    assert angles.max() <= 15.0 + 1e-9
    assert np.any(angles > 12.0)
    assert np.any(i == j) and np.any(angles == 0.0)


def test_a_bound_below_the_grid_step_leaves_only_identical_pairs(table: PoseTable) -> None:
    i, j = sampler(table, max_error_deg=1e-3).sample_indices(300, np.random.default_rng(4))
    assert len(i) == 300
    assert np.array_equal(i, j)


def test_egocentric_error_is_zero_for_a_pose_paired_with_itself(table: PoseTable) -> None:
    idx = np.arange(len(table))
    x, _ = sampler(table, "activations").make_inputs(idx, idx)
    np.testing.assert_allclose(x[:, :2], 0.0, atol=1e-6)


def test_egocentric_error_matches_the_ik_rotations(table: PoseTable) -> None:
    s = sampler(table, "activations", max_error_deg=180.0)
    i, j = s.sample_indices(200, np.random.default_rng(5))
    x, _ = s.make_inputs(i, j)
    for k, (a, b) in enumerate(zip(i, j, strict=True)):
        v = rel_matrix(table.yaw_rad[a], table.pitch_rad[a]).T @ rel_matrix(table.yaw_rad[b], table.pitch_rad[b]) @ E_X
        theta, phi = float(x[k, 0]), float(x[k, 1])
        np.testing.assert_allclose(phi, math.atan2(v[2], math.hypot(v[0], v[1])), atol=1e-6)
        if math.hypot(v[0], v[1]) > 1e-3:  # straight up or down in the head frame, θe is arbitrary
            wrapped = (theta - math.atan2(v[1], v[0]) + math.pi) % (2 * math.pi) - math.pi  # ±π: straight behind
            assert abs(wrapped) < 1e-5
        back = [math.cos(phi) * math.cos(theta), math.cos(phi) * math.sin(theta), math.sin(phi)]
        np.testing.assert_allclose(back, v, atol=1e-6)


def test_activations_variant_carries_the_current_activations_and_targets_the_next(table: PoseTable) -> None:
    s = sampler(table, "activations")
    i, j = s.sample_indices(300, np.random.default_rng(6))
    x, y = s.make_inputs(i, j)
    assert np.array_equal(x[:, 2:], table.activations[i])
    assert np.array_equal(y, table.activations[j])
    assert not np.array_equal(y, x[:, 2:])


def test_state_variant_gives_head_angles_and_gravity_in_the_base_frame(table: PoseTable) -> None:
    s = sampler(table, "state")
    i, j = s.sample_indices(300, np.random.default_rng(7))
    x, y = s.make_inputs(i, j)
    np.testing.assert_allclose(x[:, 2], table.yaw_rad[i], atol=1e-6)
    np.testing.assert_allclose(x[:, 3], table.pitch_rad[i], atol=1e-6)
    rot = base_rotations(table.shoulder_pitch_rad[i], table.shoulder_roll_rad[i])
    expected = np.einsum("kji,j->ki", rot, np.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(x[:, 4:], expected, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(x[:, 4:], axis=1), 1.0, atol=1e-6)
    assert len(np.unique(np.round(x[:, 4:], 5), axis=0)) == 9  # one gravity direction per tilt
    assert np.array_equal(y, table.activations[j])


def test_target_variant_is_the_unit_forward_vector_of_the_target_without_tilt(table: PoseTable) -> None:
    s = sampler(table, "target")
    i, j = s.sample_indices(200, np.random.default_rng(8))
    x, _ = s.make_inputs(i, j)
    expected = np.array([rel_matrix(table.yaw_rad[b], table.pitch_rad[b]) @ E_X for b in j])
    np.testing.assert_allclose(x, expected, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-6)
    # the same head pose at two tilts gives the same input
    a, b = row(table, 20.0, 10.0, tilt=0), row(table, 20.0, 10.0, tilt=8)
    xa, _ = s.make_inputs(np.array([a]), np.array([a]))
    xb, _ = s.make_inputs(np.array([b]), np.array([b]))
    assert np.array_equal(xa, xb)


def test_target_to_the_left_gives_positive_yaw_error(table: PoseTable) -> None:
    s = sampler(table, "activations")
    for pitch in (0.0, 30.0, -30.0):
        i, j = row(table, 0.0, pitch, tilt=4), row(table, 10.0, pitch, tilt=4)
        x, _ = s.make_inputs(np.array([i]), np.array([j]))
        assert x[0, 0] > 0.0
        x, _ = s.make_inputs(np.array([j]), np.array([i]))
        assert x[0, 0] < 0.0


def test_higher_target_gives_positive_pitch_error(table: PoseTable) -> None:
    s = sampler(table, "activations")
    for yaw in (0.0, 30.0, -30.0):
        i, j = row(table, yaw, 0.0, tilt=4), row(table, yaw, 10.0, tilt=4)
        x, _ = s.make_inputs(np.array([i]), np.array([j]))
        assert x[0, 1] > 0.0
        assert abs(x[0, 0]) < 1e-6
        np.testing.assert_allclose(x[0, 1], math.radians(10.0), atol=1e-6)
        x, _ = s.make_inputs(np.array([j]), np.array([i]))
        assert x[0, 1] < 0.0


def test_same_seed_gives_the_same_pairs_and_another_seed_others(table: PoseTable) -> None:
    s = sampler(table)
    a = s.sample_indices(500, np.random.default_rng(9))
    b = sampler(table).sample_indices(500, np.random.default_rng(9))
    c = s.sample_indices(500, np.random.default_rng(10))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not (np.array_equal(a[0], c[0]) and np.array_equal(a[1], c[1]))
    xa, ya = s.sample(500, np.random.default_rng(9))
    assert np.array_equal(xa, s.make_inputs(*a)[0]) and np.array_equal(ya, s.make_inputs(*a)[1])


def test_successive_draws_from_one_generator_differ(table: PoseTable) -> None:
    s = sampler(table)
    rng = np.random.default_rng(11)
    first, second = s.sample_indices(500, rng), s.sample_indices(500, rng)
    assert not np.array_equal(first[0], second[0])


def test_fixed_set_is_stable_across_calls_and_independent_of_sampling(table: PoseTable) -> None:
    s = sampler(table)
    x1, y1 = s.fixed(400, seed=3)
    s.sample(1000, np.random.default_rng(0))
    x2, y2 = s.fixed(400, seed=3)
    x3, _ = sampler(table).fixed(400, seed=3)
    assert np.array_equal(x1, x2) and np.array_equal(y1, y2) and np.array_equal(x1, x3)
    x4, _ = s.fixed(400, seed=4)
    assert not np.array_equal(x1, x4)


def test_from_dataset_keeps_only_feasible_poses(dataset: Dataset, table: PoseTable) -> None:
    infeasible = dataset.load(["head_index", "tilt_index"], statuses=("infeasible",))
    assert len(infeasible["head_index"]) == 18
    assert len(table) == 1089 - 18
    kept = set(zip(table.head_index.tolist(), table.tilt_index.tolist(), strict=True))
    dropped = set(zip(infeasible["head_index"].tolist(), infeasible["tilt_index"].tolist(), strict=True))
    assert not kept & dropped
    assert table.n_tilts == 9
    assert table.muscle_names == dataset.muscle_names


def test_from_dataset_splits_are_disjoint_by_head_pose(dataset: Dataset, table: PoseTable) -> None:
    splits = {name: PoseTable.from_dataset(dataset, name) for name in ("train", "val", "test")}
    heads = {name: set(t.head_index.tolist()) for name, t in splits.items()}
    assert not heads["train"] & heads["val"]
    assert not heads["train"] & heads["test"]
    assert not heads["val"] & heads["test"]
    assert sum(len(t) for t in splits.values()) == len(table)
    assert len(splits["train"]) > len(splits["val"]) > 0 and len(splits["test"]) > 0


def test_split_sampler_draws_only_from_its_split(dataset: Dataset) -> None:
    val = PoseTable.from_dataset(dataset, "val")
    i, j = PairSampler(val, PairSpec(max_error_deg=180.0)).sample_indices(300, np.random.default_rng(12))
    assert i.max() < len(val) and j.max() < len(val)


@pytest.mark.parametrize("bound", [0.0, -5.0, 180.5, math.nan, math.inf])
def test_bad_error_bound_is_rejected(bound: float) -> None:
    with pytest.raises(ValueError, match="max_error_deg"):
        PairSpec(max_error_deg=bound)


def test_unknown_inputs_variant_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown pair inputs 'pose'"):
        PairSpec(inputs="pose")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown pair inputs"):
        n_inputs("pose")  # type: ignore[arg-type]


def test_full_half_turn_bound_is_allowed() -> None:
    assert PairSpec(max_error_deg=180.0).max_error_deg == 180.0


def test_empty_table_is_rejected(table: PoseTable) -> None:
    empty = {name: getattr(table, name)[:0] for name in FIELDS}
    with pytest.raises(ValueError, match="empty"):
        PoseTable(empty)


def test_table_with_mismatched_field_lengths_is_rejected(table: PoseTable) -> None:
    arrays = {name: getattr(table, name) for name in FIELDS}
    arrays["activations"] = arrays["activations"][:-1]
    with pytest.raises(ValueError, match="activations"):
        PoseTable(arrays)


def test_pairs_across_tilts_are_rejected(table: PoseTable) -> None:
    a, b = row(table, 0.0, 0.0, tilt=0), row(table, 0.0, 0.0, tilt=1)
    with pytest.raises(ValueError, match="tilt"):
        sampler(table).make_inputs(np.array([a]), np.array([b]))


def test_negative_pair_count_is_rejected(table: PoseTable) -> None:
    with pytest.raises(ValueError, match="non-negative"):
        sampler(table).sample(-1, np.random.default_rng(0))
    x, y = sampler(table).sample(0, np.random.default_rng(0))
    assert x.shape == (0, 74) and y.shape == (0, 72)


# --- a dataset with an effective-gravity axis (issue 15) --------------------------------------------------------


@pytest.fixture(scope="module")
def gravity_table(tmp_path_factory: pytest.TempPathFactory) -> PoseTable:
    from neckhead.bench.tiny_model import tiny_dataset
    from neckhead.data.grid import parse_grid

    grid = parse_grid("head=-50:50:10,shoulders=-25:25:25,shard=11,gravity_g=0.8:1.2:0.4")
    data = tiny_dataset(tmp_path_factory.mktemp("gravity-data"), grid)
    return PoseTable.from_dataset(Dataset(str(data)), None)


def test_pairs_share_their_tilt_and_their_gravity_magnitude(gravity_table: PoseTable) -> None:
    assert sorted(set(gravity_table.gravity_g)) == [0.8, 1.2] and gravity_table.n_tilts == 9 * 2
    i, j = sampler(gravity_table).sample_indices(5_000, np.random.default_rng(3))
    assert np.array_equal(gravity_table.tilt_index[i], gravity_table.tilt_index[j])
    assert np.array_equal(gravity_table.gravity_g[i], gravity_table.gravity_g[j])


def test_the_state_input_is_the_effective_gravity_in_g(gravity_table: PoseTable) -> None:
    s = sampler(gravity_table, "state")
    i, j = s.sample_indices(2_000, np.random.default_rng(4))
    x, _ = s.make_inputs(i, j)
    assert np.allclose(np.linalg.norm(x[:, 4:7], axis=1), gravity_table.gravity_g[i], atol=1e-6)


def test_a_dataset_without_a_gravity_axis_is_at_1_g(table: PoseTable) -> None:
    assert np.all(table.gravity_g == 1.0) and np.array_equal(table.condition, table.tilt_index)
