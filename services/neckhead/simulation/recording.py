"""The per-tick table of a closed-loop run (a simulation session's recording, or `neckhead eval --record FILE`).

One row per control tick, float64, columns in this order:

    t_s, head_yaw_deg, head_pitch_deg            head direction in the world
    target_yaw_deg, target_pitch_deg             the doll's direction from the eyes, in the shoulder base's frame
    shoulder_pitch_deg, shoulder_roll_deg
    head_error_deg, gaze_error_deg
    <muscle name> x n_muscles                    the muscles' activation state, in the model's muscle order
    face_<expression> x len(EXPRESSIONS)         blend weights
    base_x_m, base_y_m, base_z_m                 the shoulder base's translation (the wagon), world frame
    base_error_m, base_error_deg                 the base's largest distance / angle from its path within the tick
    specific_force_x_m_s2, _y_m_s2, _z_m_s2      the base accelerometer's specific force a - g over the tick,
                                                 world frame (0, 0, 9.81 at rest)

The wagon's columns come last, so that every column before them keeps its place of earlier recordings.

Written as parquet (pyarrow) or CSV. `RecordingRing` keeps the last N rows of a live session in a preallocated
ring (memory bounded however long the session runs); `rollout_table` turns a loop `Rollout` into the same table.
Framework-free: numpy, and pyarrow only when parquet is written.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from neckhead.simulation.face import EXPRESSIONS
from neckhead.simulation.loop import Rollout

Format = Literal["parquet", "csv"]
FORMATS: tuple[Format, ...] = ("parquet", "csv")
LEADING_COLUMNS: tuple[str, ...] = (
    "t_s",
    "head_yaw_deg",
    "head_pitch_deg",
    "target_yaw_deg",
    "target_pitch_deg",
    "shoulder_pitch_deg",
    "shoulder_roll_deg",
    "head_error_deg",
    "gaze_error_deg",
)

BASE_COLUMNS: tuple[str, ...] = (
    "base_x_m",
    "base_y_m",
    "base_z_m",
    "base_error_m",
    "base_error_deg",
    "specific_force_x_m_s2",
    "specific_force_y_m_s2",
    "specific_force_z_m_s2",
)


def recording_columns(muscles: Sequence[str]) -> tuple[str, ...]:
    """The table's column names for a model with these muscles (in their order)."""
    return (*LEADING_COLUMNS, *muscles, *(f"face_{e}" for e in EXPRESSIONS), *BASE_COLUMNS)


@dataclass(frozen=True)
class RecordingTable:
    columns: tuple[str, ...]
    data: np.ndarray
    """(rows, len(columns)) float64."""

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.shape[1] != len(self.columns):
            raise ValueError(f"recording data of shape {self.data.shape} does not fit {len(self.columns)} columns")

    @property
    def rows(self) -> int:
        return int(self.data.shape[0])

    def column(self, name: str) -> np.ndarray:
        return np.asarray(self.data[:, self.columns.index(name)])


class RecordingRing:
    """The last `capacity` rows of a live run, in a preallocated ring (appending never allocates)."""

    def __init__(self, muscles: Sequence[str], capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"recording capacity must be >= 1 row, got {capacity}")
        self.columns = recording_columns(muscles)
        self._buf = np.full((capacity, len(self.columns)), np.nan, dtype=np.float64)
        self._next = 0
        self._count = 0

    @property
    def capacity(self) -> int:
        return int(self._buf.shape[0])

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        self._next = 0
        self._count = 0

    def append(self, row: np.ndarray) -> None:
        self._buf[self._next] = row
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def table(self) -> RecordingTable:
        """A copy of the rows held, oldest first."""
        if self._count < self.capacity:
            data = self._buf[: self._count].copy()
        else:
            data = np.concatenate([self._buf[self._next :], self._buf[: self._next]])
        return RecordingTable(self.columns, data)


def tick_row(
    *,
    t_s: float,
    head_yaw_deg: float,
    head_pitch_deg: float,
    target_yaw_deg: float,
    target_pitch_deg: float,
    shoulder_pitch_deg: float,
    shoulder_roll_deg: float,
    head_error_deg: float,
    gaze_error_deg: float,
    activations: np.ndarray,
    face: dict[str, float],
    base_m: Sequence[float],
    base_error_m: float,
    base_error_deg: float,
    specific_force_m_s2: Sequence[float],
) -> np.ndarray:
    """One row in the column order of `recording_columns`."""
    lead = [
        t_s,
        head_yaw_deg,
        head_pitch_deg,
        target_yaw_deg,
        target_pitch_deg,
        shoulder_pitch_deg,
        shoulder_roll_deg,
        head_error_deg,
        gaze_error_deg,
    ]
    return np.concatenate(
        [
            np.asarray(lead, dtype=np.float64),
            np.asarray(activations, dtype=np.float64),
            np.asarray([face.get(e, math.nan) for e in EXPRESSIONS], dtype=np.float64),
            np.asarray([*base_m, base_error_m, base_error_deg, *specific_force_m_s2], dtype=np.float64),
        ]
    )


def rollout_table(rollout: Rollout, muscles: Sequence[str] | None = None) -> RecordingTable:
    """A whole run's table (what `neckhead eval --record FILE` writes)."""
    from neckhead.biomech.names import MUSCLES

    names = tuple(muscles) if muscles is not None else MUSCLES
    columns = recording_columns(names)
    n = len(rollout.t_s)
    data = np.full((n, len(columns)), np.nan, dtype=np.float64)
    data[:, 0] = rollout.t_s
    data[:, 1:3] = rollout.head_world_deg
    data[:, 3:5] = rollout.target_base_deg
    data[:, 5:7] = rollout.shoulder_deg
    data[:, 7] = rollout.head_error_deg
    data[:, 8] = rollout.gaze_error_deg
    act0 = len(LEADING_COLUMNS)
    if rollout.activations.shape == (n, len(names)):
        data[:, act0 : act0 + len(names)] = rollout.activations
    face0 = len(LEADING_COLUMNS) + len(names)
    data[:, face0 : face0 + len(EXPRESSIONS)] = rollout.face
    base0 = face0 + len(EXPRESSIONS)
    data[:, base0 : base0 + 3] = rollout.base_m.reshape(n, 3)
    data[:, base0 + 3 : base0 + 5] = rollout.base_error.reshape(n, 2)
    data[:, base0 + 5 : base0 + 8] = rollout.specific_force_world.reshape(n, 3)
    return RecordingTable(columns, data)


def encode_recording(table: RecordingTable, fmt: Format) -> bytes:
    """The table as parquet or CSV bytes (CSV: a header row, then one line per tick, NaN as empty)."""
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrow = pa.table({name: pa.array(table.data[:, k], type=pa.float64()) for k, name in enumerate(table.columns)})
        sink = io.BytesIO()
        pq.write_table(arrow, sink, compression="zstd")
        return sink.getvalue()
    if fmt == "csv":
        out = io.StringIO()
        out.write(",".join(table.columns) + "\n")
        for row in table.data:
            out.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
        return out.getvalue().encode()
    raise ValueError(f"unknown recording format {fmt!r}; one of {', '.join(FORMATS)}")


def read_recording(data: bytes, fmt: Format) -> RecordingTable:
    """The inverse of `encode_recording` (tests and tools)."""
    if fmt == "parquet":
        import pyarrow.parquet as pq

        arrow = pq.read_table(io.BytesIO(data))
        cols = tuple(arrow.column_names)
        values = np.column_stack([arrow.column(c).to_numpy() for c in cols]) if cols else np.zeros((0, 0))
        return RecordingTable(cols, values.reshape(arrow.num_rows, len(cols)).astype(np.float64))
    lines = data.decode().splitlines()
    cols = tuple(lines[0].split(","))
    rows = [[float(v) if v else math.nan for v in line.split(",")] for line in lines[1:]]
    return RecordingTable(cols, np.asarray(rows, dtype=np.float64).reshape(len(rows), len(cols)))


def write_recording(table: RecordingTable, path: Path, fmt: Format | None = None) -> Path:
    """Write the table to `path` (format from `fmt`, else the suffix: .parquet or .csv)."""
    path = Path(path)
    chosen: str = fmt or path.suffix.lstrip(".").lower()
    if chosen not in FORMATS:
        raise ValueError(f"cannot tell the recording format of {path}: use a .parquet or .csv name")
    path.write_bytes(encode_recording(table, "parquet" if chosen == "parquet" else "csv"))
    return path
