"""`neckhead eval --record`: the wagon's columns (base translation, tracking error, specific force) after the
columns earlier recordings had, in their places."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from neckhead.cli import main
from neckhead.simulation.recording import BASE_COLUMNS, LEADING_COLUMNS, read_recording

BUMP_HZ, BUMP_M = 2.0, 0.01


def bumps_scenario(path: Path) -> Path:
    """2 s of vertical bumps at 2 Hz, 1 cm high (peak 1.6 m/s²), the doll 1 m ahead, carried on the wagon."""
    t = np.round(np.arange(0, 201) * 0.01, 2)
    z = BUMP_M * np.sin(2 * math.pi * (BUMP_HZ / 2) * t) ** 2
    doc = {
        "name": "bumps",
        "duration_s": 2.0,
        "target": {"keys": [[float(a), 1.0, 0.0, 0.17 + float(b)] for a, b in zip(t, z, strict=True)]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
        "base": {"keys": [[float(a), 0.0, 0.0, float(b)] for a, b in zip(t, z, strict=True)]},
    }
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_eval_record_of_a_wagon_scenario_has_the_moving_base(tmp_path: Path, suffix: str) -> None:
    from neckhead.biomech.names import MUSCLES
    from neckhead.simulation.face import EXPRESSIONS

    record = tmp_path / f"run{suffix}"
    scenario = bumps_scenario(tmp_path / "bumps.json")
    args = ["eval", "--controller", "oracle", "--scenario", str(scenario), "--out", str(tmp_path / "m.json")]
    assert main([*args, "--record", str(record)]) == 0
    table = read_recording(record.read_bytes(), "parquet" if suffix == ".parquet" else "csv")
    # the earlier columns in their places, the wagon's after them
    old = (*LEADING_COLUMNS, *MUSCLES, *(f"face_{e}" for e in EXPRESSIONS))
    assert table.columns[: len(old)] == old and table.columns[len(old) :] == BASE_COLUMNS
    assert bool(np.all(np.isfinite(table.data)))
    t, z = table.column("t_s"), table.column("base_z_m")
    intended = BUMP_M * np.sin(2 * math.pi * (BUMP_HZ / 2) * t) ** 2
    assert z.max() > 0.9 * BUMP_M and np.max(np.abs(z - intended)) < 1e-4
    assert np.max(np.abs(table.column("base_x_m"))) < 1e-6 and np.max(np.abs(table.column("base_y_m"))) < 1e-6
    assert table.column("base_error_m").max() < 1e-4  # the 0.1 mm tracking target
    # specific force a - g: z swings about 9.81 by the bumps' acceleration, (2π·2 Hz)² · 1 cm / 2 ≈ 0.79 m/s²
    fz = table.column("specific_force_z_m_s2")
    assert float(np.median(fz)) == pytest.approx(9.81, abs=0.1)
    assert 0.5 < (fz.max() - fz.min()) / 2 < 1.2
