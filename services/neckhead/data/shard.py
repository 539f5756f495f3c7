"""The shard format: one `.npy` structured array per task, one row per sample.

`.npy` because it is numpy's own stable format, memory-maps (`np.load(mmap_mode="r")`) and its bytes depend only
on the data (no timestamps, unlike `.npz`), so re-running a shard reproduces its file exactly.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Sequence
from typing import Any

import numpy as np

FORMAT_VERSION = "neckhead.shard/1"

STATUS_FEASIBLE = 0
"""The moment balance holds within the solver's tolerance."""
STATUS_INFEASIBLE = 1
"""No activations in [0, 1] balance the pose: the penalized least-squares solution, with its residual."""
STATUS_UNREACHABLE = 2
"""The IK cannot reach the head pose (third-party models with a smaller range); arrays are NaN."""
STATUS_NAMES = {STATUS_FEASIBLE: "feasible", STATUS_INFEASIBLE: "infeasible", STATUS_UNREACHABLE: "unreachable"}


def record_dtype(n_muscles: int, nq: int, load_fields: Sequence[str] = ()) -> np.dtype[Any]:
    """One sample: grid indices, angles (radians), status, residual, activations, muscle lengths, qpos; then one
    float64 per load axis of the grid (`neckhead.data.grid.LOAD_AXES`, e.g. gravity_g), none for a grid without."""
    return np.dtype(
        [
            ("sample", "<i8"),
            ("head_index", "<i4"),
            ("tilt_index", "<i4"),
            ("yaw_rad", "<f8"),
            ("pitch_rad", "<f8"),
            ("shoulder_pitch_rad", "<f8"),
            ("shoulder_roll_rad", "<f8"),
            ("head_yaw_world_rad", "<f8"),
            ("head_pitch_world_rad", "<f8"),
            ("status", "i1"),
            ("residual_nm", "<f8"),
            ("activations", "<f8", (n_muscles,)),
            ("muscle_lengths_m", "<f8", (n_muscles,)),
            ("qpos", "<f8", (nq,)),
            *((name, "<f8") for name in load_fields),
        ]
    )


def encode(records: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, records, allow_pickle=False)
    return buf.getvalue()


def decode(data: bytes) -> np.ndarray:
    out: np.ndarray = np.load(io.BytesIO(data), allow_pickle=False)
    return out


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def status_counts(records: np.ndarray) -> dict[str, int]:
    status = records["status"]
    return {name: int(np.count_nonzero(status == code)) for code, name in STATUS_NAMES.items()}
