"""The shard format: record layout, lossless and byte-deterministic `.npy` encoding, checksums, status counts."""

from __future__ import annotations

import hashlib
import io

import numpy as np
import pytest

from neckhead.data import shard

N_MUSCLES, NQ = 4, 6


def make_records(n: int = 25, seed: int = 7) -> np.ndarray:
    """A structured array of `n` rows filled with pseudo-random values (NaN rows included, like unreachable poses)."""
    rng = np.random.default_rng(seed)
    records = np.zeros(n, dtype=shard.record_dtype(N_MUSCLES, NQ))
    for name in records.dtype.names or ():
        field = records[name]
        if field.dtype.kind == "f":
            records[name] = rng.normal(size=field.shape)
        else:
            records[name] = rng.integers(0, 3, size=field.shape)
    records["sample"] = np.arange(n)
    records["activations"][3:5] = np.nan
    records["qpos"][4:6] = np.nan
    return records


def test_record_dtype_has_the_documented_fields_in_order() -> None:
    dtype = shard.record_dtype(N_MUSCLES, NQ)
    assert dtype.names == (
        "sample",
        "head_index",
        "tilt_index",
        "yaw_rad",
        "pitch_rad",
        "shoulder_pitch_rad",
        "shoulder_roll_rad",
        "head_yaw_world_rad",
        "head_pitch_world_rad",
        "status",
        "residual_nm",
        "activations",
        "muscle_lengths_m",
        "qpos",
    )


def test_record_dtype_sizes_per_sample_arrays_by_muscle_and_dof_count() -> None:
    dtype = shard.record_dtype(72, 27)
    assert dtype["activations"].shape == (72,)
    assert dtype["muscle_lengths_m"].shape == (72,)
    assert dtype["qpos"].shape == (27,)
    assert dtype["yaw_rad"].shape == ()


def test_record_dtype_scalar_fields_have_fixed_little_endian_types() -> None:
    dtype = shard.record_dtype(N_MUSCLES, NQ)
    assert dtype["sample"] == np.dtype("<i8")
    assert dtype["head_index"] == np.dtype("<i4")
    assert dtype["tilt_index"] == np.dtype("<i4")
    assert dtype["status"] == np.dtype("i1")
    assert dtype["residual_nm"] == np.dtype("<f8")
    assert dtype["activations"].base == np.dtype("<f8")


def test_record_dtype_is_packed() -> None:
    # 8 + 4 + 4 + 6 * 8 (angles) + 1 (status) + 8 (residual) + 8 * (2 * muscles + nq)
    assert shard.record_dtype(N_MUSCLES, NQ).itemsize == 73 + 8 * (2 * N_MUSCLES + NQ)


def test_encode_decode_round_trip_preserves_the_array_exactly() -> None:
    records = make_records()
    decoded = shard.decode(shard.encode(records))
    assert decoded.dtype == records.dtype
    assert decoded.shape == records.shape
    assert decoded.tobytes() == records.tobytes()  # bitwise, so NaN payloads count too


def test_encode_decode_round_trip_of_an_empty_shard() -> None:
    records = make_records(0)
    decoded = shard.decode(shard.encode(records))
    assert decoded.dtype == records.dtype
    assert decoded.shape == (0,)


def test_encoding_equal_arrays_gives_identical_bytes() -> None:
    assert shard.encode(make_records(seed=3)) == shard.encode(make_records(seed=3))


def test_encoding_differs_when_one_value_differs() -> None:
    a, b = make_records(), make_records()
    b["residual_nm"][10] += 1e-9
    assert shard.encode(a) != shard.encode(b)


def test_encoded_bytes_are_a_standard_npy_file() -> None:
    data = shard.encode(make_records())
    assert data.startswith(b"\x93NUMPY")
    loaded = np.load(io.BytesIO(data), allow_pickle=False)
    assert loaded.tobytes() == make_records().tobytes()


def test_sha256_is_the_hex_sha256_of_the_bytes() -> None:
    assert shard.sha256(b"") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    data = shard.encode(make_records())
    assert shard.sha256(data) == hashlib.sha256(data).hexdigest()


def test_sha256_of_an_encoded_shard_is_stable_across_encodings() -> None:
    first = shard.sha256(shard.encode(make_records(seed=11)))
    second = shard.sha256(shard.encode(make_records(seed=11)))
    assert first == second
    assert len(first) == 64


def test_encode_refuses_object_arrays() -> None:
    with pytest.raises(ValueError, match="pickle"):
        shard.encode(np.array([{"a": 1}], dtype=object))


def test_decode_refuses_pickled_data() -> None:
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="pickle"):
        shard.decode(buf.getvalue())


def test_status_counts_counts_each_status_by_name() -> None:
    records = make_records(10)
    records["status"] = [0, 0, 0, 0, 0, 1, 1, 2, 0, 1]
    assert shard.status_counts(records) == {"feasible": 6, "infeasible": 3, "unreachable": 1}


def test_status_counts_of_an_empty_shard_are_zero() -> None:
    assert shard.status_counts(make_records(0)) == {"feasible": 0, "infeasible": 0, "unreachable": 0}


def test_status_counts_ignore_unknown_codes() -> None:
    records = make_records(4)
    records["status"] = [0, 7, -1, 2]
    assert shard.status_counts(records) == {"feasible": 1, "infeasible": 0, "unreachable": 1}


def test_status_codes_and_names_match() -> None:
    assert shard.STATUS_NAMES == {
        shard.STATUS_FEASIBLE: "feasible",
        shard.STATUS_INFEASIBLE: "infeasible",
        shard.STATUS_UNREACHABLE: "unreachable",
    }
    assert (shard.STATUS_FEASIBLE, shard.STATUS_INFEASIBLE, shard.STATUS_UNREACHABLE) == (0, 1, 2)
