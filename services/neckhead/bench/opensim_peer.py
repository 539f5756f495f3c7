"""OpenSim 4.6's own Static Optimization on an .osim model: the peer anchor of the statics benchmark.

We time our MuJoCo static optimization against OpenSim running its stock AnalyzeTool +
StaticOptimization (default settings) on the same quasi-static poses, so the comparison is against
what an OpenSim user would actually get, not a re-implementation. OpenSim is an optional dependency
(the ``peer`` extra) and is imported lazily: this module imports fine without it.

OpenSim quirks this module handles:

- AnalyzeTool derives speeds and accelerations from quintic GCV splines of the coordinates, so it
  needs at least 6 frames and a slow sweep (large ``frame_dt_s``) to be quasi-static.
- Coordinates missing from the motion are set to 0 and then assembled, which enforces the model's
  CoordinateCouplerConstraints for the dependent coordinates; clamped coordinates are silently
  clamped to their range, so out-of-range poses are rejected here instead.
- OpenSim's logger writes ``opensim.log`` into the current directory by default; it is redirected to
  ``work_dir`` and quietened for the run (the logger is process-wide).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "INSTALL_HINT",
    "MIN_FRAMES",
    "OpenSimStaticsResult",
    "marginal_ms_per_frame",
    "opensim_available",
    "run_opensim_static_optimization",
]

FloatArray = npt.NDArray[np.float64]

INSTALL_HINT = "pip install opensim==4.6"
"""The fix named when OpenSim is missing (PyPI wheels exist for CPython 3.11-3.13)."""

MIN_FRAMES = 6
"""AnalyzeTool's quintic GCV splines need at least 6 data points per coordinate."""

_RUN_NAME = "opensim_peer"
_SO_NAME = "StaticOptimization"
_LOG_NAME = "opensim.log"
_MOTION_NAME = "motion.mot"
_RANGE_SLACK_RAD = 1e-12
# Assembly moves the requested coordinates by ~1e-10 rad; anything beyond this tolerance means
# OpenSim solved a different pose than the one asked for.
_COORD_TOL_RAD = 1e-5
_CONSTRAINT_TOL = 1e-6
_FAILED_FRAME_RE = re.compile(r"could not find a solution at time = ([-+0-9.eEinfa]+)")


@dataclass(frozen=True)
class OpenSimStaticsResult:
    """OpenSim's per-frame Static Optimization solution and its cost, for the peer comparison."""

    n_frames: int
    wall_s: float
    """Wall time of AnalyzeTool.run(): not the model loading, but its own initSystem() and the assembly of every
    frame are in it, so ms_per_frame is a total; see `marginal_ms_per_frame` for the cost of one more frame."""
    ms_per_frame: float
    activations: FloatArray  # (n_frames, n_muscles), OpenSim's solved activations, .osim muscle order
    muscle_names: tuple[str, ...]
    opensim_version: str
    unsolved_frames: tuple[int, ...] = ()  # frames where OpenSim's optimizer reported no solution

    @property
    def all_solved(self) -> bool:
        """True when OpenSim found a solution at every frame (its failures still yield a row)."""
        return not self.unsolved_frames


def _import_opensim() -> Any:
    """Import OpenSim lazily, so the benchmark and its tests run without the optional extra."""
    try:
        import opensim
    except (ImportError, OSError) as exc:
        raise RuntimeError(
            "OpenSim's Python package is needed for the OpenSim peer anchor but cannot be imported "
            f"({exc}); install it with `{INSTALL_HINT}` (PyPI has wheels for CPython 3.11-3.13)."
        ) from exc
    return opensim


def opensim_available() -> bool:
    """True when ``import opensim`` works, so callers can skip the peer anchor instead of failing."""
    try:
        _import_opensim()
    except RuntimeError:
        return False
    return True


def _validated_frames(coordinates_rad: Mapping[str, npt.ArrayLike]) -> tuple[dict[str, FloatArray], int]:
    """Check the poses before paying for OpenSim: 1-D, equal length, finite, at least MIN_FRAMES."""
    if not coordinates_rad:
        raise ValueError("coordinates_rad is empty: give at least one independent coordinate's values")
    frames: dict[str, FloatArray] = {}
    n_frames = -1
    for name, values in coordinates_rad.items():
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim != 1:
            raise ValueError(f"coordinate {name!r}: expected 1-D values (one per frame), got {arr.shape}")
        if n_frames < 0:
            n_frames = arr.size
        elif arr.size != n_frames:
            raise ValueError(f"coordinate {name!r} has {arr.size} frames, others have {n_frames}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"coordinate {name!r} has non-finite values")
        frames[name] = arr
    if n_frames < MIN_FRAMES:
        raise ValueError(
            f"OpenSim's AnalyzeTool needs at least {MIN_FRAMES} frames (it fits quintic splines to the "
            f"motion to get speeds and accelerations); got {n_frames}"
        )
    return frames, n_frames


@contextmanager
def _opensim_log(osim: Any, log_path: Path) -> Iterator[None]:
    """Send OpenSim's process-wide log to ``log_path`` instead of ./opensim.log, and restore its level.

    OpenSim has one file sink; any earlier one (e.g. the default ./opensim.log) is closed, and none is
    left open afterwards.
    """
    logger = osim.Logger
    previous_level = logger.getLevel()
    log_path.unlink(missing_ok=True)
    logger.removeFileSink()
    logger.addFileSink(str(log_path))
    try:
        yield
    finally:
        if logger.getLevel() != previous_level:
            logger.setLevel(previous_level)
        logger.removeFileSink()


def _independent_coordinates(model: Any, state: Any) -> dict[str, Any]:
    """The coordinates a pose may set: neither locked nor driven by a constraint (e.g. a coupler)."""
    coordinate_set = model.getCoordinateSet()
    coords = (coordinate_set.get(i) for i in range(coordinate_set.getSize()))
    return {c.getName(): c for c in coords if not c.isConstrained(state)}


def _full_pose(
    frames: Mapping[str, FloatArray], free: Mapping[str, Any], state: Any, n_frames: int
) -> dict[str, FloatArray]:
    """Every independent coordinate per frame (0 where not given, as OpenSim itself would fill)."""
    unknown = sorted(set(frames) - set(free))
    if unknown:
        raise ValueError(
            f"unknown or non-independent coordinate(s) {unknown}; the model's independent coordinates "
            f"are {sorted(free)}"
        )
    pose: dict[str, FloatArray] = {}
    for name, coord in free.items():
        values = frames.get(name, np.zeros(n_frames))
        if coord.getClamped(state):
            lo, hi = coord.getRangeMin(), coord.getRangeMax()
            bad = (values < lo - _RANGE_SLACK_RAD) | (values > hi + _RANGE_SLACK_RAD)
            if np.any(bad):
                given = "" if name in frames else " (not given, so 0)"
                raise ValueError(
                    f"coordinate {name!r}{given} leaves its clamped range [{lo:.6g}, {hi:.6g}] rad at "
                    f"frame {int(np.argmax(bad))}; OpenSim would silently clamp it and solve another pose"
                )
        pose[name] = values
    return pose


def _write_motion(path: Path, times: FloatArray, pose: Mapping[str, FloatArray]) -> None:
    """Write the poses as an OpenSim .mot (radians), the input AnalyzeTool turns into states."""
    names = list(pose)
    lines = [
        _RUN_NAME,
        "version=1",
        f"nRows={times.size}",
        f"nColumns={len(names) + 1}",
        "inDegrees=no",
        "endheader",
        "\t".join(["time", *names]),
    ]
    for i, t in enumerate(times):
        lines.append("\t".join(f"{float(v):.17g}" for v in (t, *(pose[n][i] for n in names))))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _storage_arrays(storage: Any) -> tuple[FloatArray, FloatArray, list[str]]:
    """An OpenSim Storage as (times, data, column labels without 'time')."""
    label_array = storage.getColumnLabels()
    labels = [label_array.get(i) for i in range(1, label_array.getSize())]
    n_rows = storage.getSize()
    times = np.empty(n_rows)
    data = np.empty((n_rows, len(labels)))
    for i in range(n_rows):
        row = storage.getStateVector(i)
        values = row.getData()
        if values.getSize() != len(labels):
            raise RuntimeError(f"OpenSim storage row {i}: {values.getSize()} values, {len(labels)} labels")
        times[i] = row.getTime()
        data[i] = [values.get(j) for j in range(values.getSize())]
    return times, data, labels


def _check_assembled_states(model: Any, state: Any, states: Any, pose: Mapping[str, FloatArray]) -> None:
    """Make sure OpenSim will solve the requested poses, with the coupled coordinates satisfying the
    model's constraints (AnalyzeTool assembles each frame and may relax constraints when that fails).
    """
    _, data, labels = _storage_arrays(states)
    column = {label: k for k, label in enumerate(labels)}
    coordinate_set = model.getCoordinateSet()
    coords = [coordinate_set.get(i) for i in range(coordinate_set.getSize())]
    unlocked = [(c, column[f"{c.getAbsolutePathString()}/value"]) for c in coords if not c.getLocked(state)]
    by_name = {c.getName(): k for c, k in unlocked}
    for name, wanted in pose.items():
        worst = float(np.max(np.abs(data[:, by_name[name]] - wanted)))
        if worst > _COORD_TOL_RAD:
            raise RuntimeError(f"OpenSim assembled {name!r} up to {worst:.3g} rad off the requested pose")
    for i in range(data.shape[0]):
        for coord, k in unlocked:
            coord.setValue(state, float(data[i, k]), False)
        model.realizePosition(state)
        q_err = np.asarray(state.getQErr().to_numpy(), dtype=np.float64)
        if q_err.size and float(np.max(np.abs(q_err))) > _CONSTRAINT_TOL:
            raise RuntimeError(
                f"OpenSim's assembled frame {i} violates the model's constraints by {float(np.max(np.abs(q_err))):.3g}"
            )


def _unsolved_frames(log_text: str, times: FloatArray) -> tuple[int, ...]:
    """Frames where StaticOptimization logged that its optimizer found no solution."""
    failed_times = [float(m.group(1).rstrip(".")) for m in _FAILED_FRAME_RE.finditer(log_text)]
    return tuple(sorted({int(np.argmin(np.abs(times - t))) for t in failed_times}))


def run_opensim_static_optimization(
    osim_path: Path,
    coordinates_rad: Mapping[str, npt.ArrayLike],
    work_dir: Path,
    frame_dt_s: float = 1.0,
) -> OpenSimStaticsResult:
    """Run OpenSim's stock Static Optimization on ``osim_path`` for the given quasi-static poses.

    ``coordinates_rad`` maps independent coordinate names (as in the .osim) to one value per frame in
    radians; independent coordinates not given are held at 0 and the coupled ones follow from the
    model's constraints. ``frame_dt_s`` is large so the spline-derived accelerations vanish.
    ``work_dir`` receives the .mot, OpenSim's result files and its log (``opensim.log``).
    """
    frames, n_frames = _validated_frames(coordinates_rad)
    if not np.isfinite(frame_dt_s) or frame_dt_s <= 0.0:
        raise ValueError(f"frame_dt_s must be a positive number of seconds, got {frame_dt_s}")
    osim_path = Path(osim_path)
    if not osim_path.is_file():
        raise FileNotFoundError(f"OpenSim model not found: {osim_path}")
    osim = _import_opensim()
    work_dir = Path(work_dir).resolve()
    work_dir.mkdir(parents=True, exist_ok=True)
    log_path = work_dir / _LOG_NAME
    motion_path = work_dir / _MOTION_NAME
    times = np.arange(n_frames, dtype=np.float64) * float(frame_dt_s)
    logger = osim.Logger

    with _opensim_log(osim, log_path):
        logger.setLevel(logger.Level_Warn)  # keep the per-frame chatter off the console
        model = osim.Model(str(osim_path.resolve()))
        state = model.initSystem()
        pose = _full_pose(frames, _independent_coordinates(model, state), state, n_frames)
        _write_motion(motion_path, times, pose)
        muscle_set = model.getMuscles()
        muscle_names = tuple(muscle_set.get(i).getName() for i in range(muscle_set.getSize()))

        tool, _so = _analyze_tool(osim, model, state, work_dir, times, motion_path, pose)  # _so: kept alive, as before
        logger.setLevel(logger.Level_Warn)  # StaticOptimization reports failed frames as warnings

        start = time.perf_counter()
        ok = tool.run()
        wall_s = time.perf_counter() - start
        if not ok:
            raise RuntimeError(f"OpenSim's AnalyzeTool.run() failed; see {log_path}")
        # The analysis that ran is the model's copy, not ``so``.
        solved = osim.StaticOptimization.safeDownCast(model.getAnalysisSet().get(_SO_NAME))
        so_times, so_activations, so_labels = _storage_arrays(solved.getActivationStorage())
        version = str(osim.GetVersion())

    if so_times.size != n_frames or not np.allclose(so_times, times):
        raise RuntimeError(f"OpenSim solved {so_times.size} frames, expected {n_frames}; see {log_path}")
    activations = _activations_by_muscle(so_activations, so_labels, muscle_names, n_frames)
    return OpenSimStaticsResult(
        n_frames=n_frames,
        wall_s=wall_s,
        ms_per_frame=1e3 * wall_s / n_frames,
        activations=activations,
        muscle_names=muscle_names,
        opensim_version=version,
        unsolved_frames=_unsolved_frames(log_path.read_text(encoding="utf-8", errors="replace"), times),
    )


def _analyze_tool(
    osim: Any,
    model: Any,
    state: Any,
    work_dir: Path,
    times: FloatArray,
    motion_path: Path,
    pose: Mapping[str, FloatArray],
) -> tuple[Any, Any]:
    """An AnalyzeTool running one StaticOptimization over `times`, its states assembled from the motion file (and
    checked against `pose`), and the StaticOptimization it cloned; the logger is left at Error level."""
    logger = osim.Logger
    tool = osim.AnalyzeTool()
    tool.setName(_RUN_NAME)
    tool.setModel(model)
    tool.setResultsDir(str(work_dir))
    tool.setInitialTime(float(times[0]))
    tool.setFinalTime(float(times[-1]))
    so = osim.StaticOptimization()
    so.setName(_SO_NAME)
    so.setModel(model)
    so.setStartTime(float(times[0]))
    so.setEndTime(float(times[-1]))
    tool.updAnalysisSet().cloneAndAppend(so)
    tool.addAnalysisSetToModel()  # without it AnalyzeTool.run() runs no analysis at all
    # Assembly warns about every coordinate absent from the motion and every locked one.
    logger.setLevel(logger.Level_Error)
    tool.setStatesFromMotion(state, osim.Storage(str(motion_path)), False)
    _check_assembled_states(model, state, tool.getStatesStorage(), pose)
    return tool, so


def _activations_by_muscle(
    so_activations: FloatArray, so_labels: list[str], muscle_names: tuple[str, ...], n_frames: int
) -> FloatArray:
    """(n_frames, n_muscles) in the model's muscle order; NaN for a muscle the solver did not report (disabled)."""
    column = {label: k for k, label in enumerate(so_labels)}
    activations = np.full((n_frames, len(muscle_names)), np.nan)  # NaN: muscle disabled in the .osim
    for j, name in enumerate(muscle_names):
        if name in column:
            activations[:, j] = so_activations[:, column[name]]
    return activations


def marginal_ms_per_frame(short: OpenSimStaticsResult, long: OpenSimStaticsResult) -> float:
    """The cost of one more frame, (t_long - t_short) / (n_long - n_short) in ms, from two runs of the same tool in
    one process: the set-up inside AnalyzeTool.run() (initSystem and the like) cancels out, the per-frame work
    (assembly, splines, the optimization) stays."""
    if long.n_frames <= short.n_frames:
        raise ValueError(f"the long run needs more frames than the short one ({long.n_frames} <= {short.n_frames})")
    return 1e3 * (long.wall_s - short.wall_s) / (long.n_frames - short.n_frames)
