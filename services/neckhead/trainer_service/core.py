"""execute_run: one training run as a worker runs it, framework-free (no Celery here), idempotent.

At-least-once delivery, exactly-once effect: a run delivered again (its worker died, its time limit passed) resumes
from the run directory's last checkpoint and ends with the weights an unbroken run would have; a finished run is
reported again without training; a run cancelled by `neckhead train cancel` stops at its next checkpoint and a
resubmission with resume continues it. The trainer (torch) is imported when a run starts, never at import.

A run with `aggregate` goes on after training (or, on a run trained earlier, starts there) with the DAgger rounds of
`neckhead.control.aggregate`: each finished round is its checkpoint (RUN/aggregate/round-k with its states), so a
cancel stops after the round in progress, and a redelivery or a resubmission with resume reloads the finished
rounds and continues to the model an unbroken aggregation makes; RUN/aggregated/done.json marks it complete.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import statistics
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from neckhead.atomic import write_text_atomic
from neckhead.errors import NeckheadError
from neckhead.trainer_service.runs import Runs
from neckhead.trainer_service.spec import RunRequest, RunSpecError, check_aggregate

log = logging.getLogger("neckhead.trainer_service")

UNSTARTED = {"config.json", "progress.jsonl"}
"""What a run directory holds when its first attempt died before its first checkpoint: cleared, then a fresh start."""
REGISTERED_FILE = "registered.json"
AGGREGATED = "aggregated"
DONE_FILE = "done.json"
"""Written into RUN/aggregated/ last: the aggregation asked for is complete (a redelivery reports it again)."""


def _cancel_asked(store: Runs, run_id: str) -> bool:
    try:
        return store.cancel_requested(run_id)
    except Exception:  # the broker is away: keep training (the flag is read again at the next checkpoint)
        return False


def _clear_unstarted(run_dir: Path) -> None:
    if not run_dir.is_dir():
        return
    names = {p.name for p in run_dir.iterdir() if ".tmp-" not in p.name}
    if names and names <= UNSTARTED:
        for name in names:
            (run_dir / name).unlink(missing_ok=True)


def _register(request: RunRequest, run_dir: Path) -> str | None:
    """Add the model to the registry once: a redelivery after registration finds REGISTERED_FILE."""
    if request.register_dir is None:
        return None
    marker = run_dir / REGISTERED_FILE
    if marker.is_file():
        return str(json.loads(marker.read_text())["ref"])
    from neckhead.modelcard.registry import Registry

    name = request.register_name or run_dir.name
    version = Registry(request.register_dir).register(run_dir, name)
    ref = f"{version.name}@v{version.version}"
    write_text_atomic(marker, json.dumps({"ref": ref, "registry": request.register_dir}) + "\n")
    return ref


def _summary(run_dir: Path) -> dict[str, Any]:
    metrics: dict[str, Any] = json.loads((run_dir / "metrics.json").read_text())
    return {k: v for k, v in metrics.items() if isinstance(v, int | float | str | bool | dict | type(None))}


def _report_done(request: RunRequest, store: Runs, worker: str, model_dir: Path) -> dict[str, Any]:
    """A run whose work is all on disk (a redelivery after it finished): report it again, register it once."""
    again: dict[str, Any] = {
        "status": "done",
        "metrics": _summary(model_dir),
        "model": str(model_dir),
        "registered": _register(request, model_dir),
    }
    store.update(request.run_id, **again, worker=worker)
    return again


def _finished(run_dir: Path) -> bool:
    return (run_dir / "model.json").is_file() and (run_dir / "metrics.json").is_file()


def execute_run(request: RunRequest, store: Runs, worker: str, max_attempts: int) -> dict[str, Any]:
    """Run (or resume, or report) one training run, then its aggregation rounds if asked; returns its final record
    fields."""
    run_id, run_dir = request.run_id, Path(request.run_dir)
    attempt = store.begin_attempt(run_id)
    if attempt > max_attempts:
        reason = f"its worker died {attempt - 1} time(s) (out of memory? killed?); resubmit it to resume"
        store.update(run_id, status="failed", error=reason, worker=worker)
        return {"status": "failed", "error": reason}
    final_dir = run_dir / AGGREGATED if request.aggregate else run_dir
    if _finished(final_dir) and (not request.aggregate or _aggregation_done(run_dir, request.aggregate)):
        return _report_done(request, store, worker, final_dir)
    if _cancel_asked(store, run_id):
        store.update(run_id, status="cancelled", worker=worker, error=None)
        return {"status": "cancelled"}
    trained: dict[str, Any] = {}
    if not _finished(run_dir):
        trained = _train(request, store, worker)
        if trained["status"] != "done" or not request.aggregate:
            return trained
    if request.aggregate:
        return execute_aggregation(request, store, worker, trained)
    return _report_done(request, store, worker, run_dir)  # unreachable: a finished run without aggregation


def _train(request: RunRequest, store: Runs, worker: str) -> dict[str, Any]:
    from neckhead.trainer.config import ConfigError, preset_config
    from neckhead.trainer.loop import RunCancelledError, TrainingError
    from neckhead.trainer.run import train_run

    run_id, run_dir = request.run_id, Path(request.run_dir)
    try:
        config = dict(request.config)
        arch, preset = config.pop("arch", "sda"), config.pop("preset", "fast")
        if "hidden" in config:
            config["hidden"] = tuple(config["hidden"])
        cfg = preset_config(arch, preset, **config)
    except (ConfigError, TypeError) as exc:
        store.update(run_id, status="failed", error=f"invalid config: {exc}", worker=worker)
        return {"status": "failed", "error": f"invalid config: {exc}"}
    resume = (run_dir / "checkpoint.pt").is_file()
    if not resume:
        _clear_unstarted(run_dir)
    store.update(
        run_id, status="running", worker=worker, attempt_started_at=time.time(), resumed=resume, config=cfg.to_dict()
    )
    try:
        result = train_run(
            request.data,
            run_dir,
            cfg,
            resume=resume,
            progress=False,
            verify_data=request.verify_data,
            should_stop=lambda: _cancel_asked(store, run_id),
        )
    except RunCancelledError as exc:
        store.update(run_id, status="cancelled", error=None, note=str(exc))
        return {"status": "cancelled"}
    except TrainingError as exc:
        store.update(run_id, status="failed", error=str(exc))
        return {"status": "failed", "error": str(exc)}
    if request.aggregate:
        return {"status": "done", "wall_s": round(result.wall_s, 2)}
    registered = None
    try:
        registered = _register(request, run_dir)
    except Exception as exc:  # the model is trained and kept: say why it is not in the registry
        with contextlib.suppress(Exception):
            store.update(run_id, register_error=str(exc))
    out: dict[str, Any] = {
        "status": "done",
        "metrics": _summary(run_dir),
        "model": str(result.run_dir),
        "registered": registered,
        "wall_s": round(result.wall_s, 2),
    }
    store.update(run_id, **out, error=None)
    return out


# --- aggregation: DAgger rounds after training (control/aggregate.py), each round a checkpoint ---


def _aggregation_done(run_dir: Path, fields: dict[str, Any]) -> bool:
    """RUN/aggregated holds the aggregation asked for (not an earlier one with other settings)."""
    try:
        done = json.loads((run_dir / AGGREGATED / DONE_FILE).read_text())
        return bool(done.get("aggregate") == check_aggregate(fields))
    except (OSError, ValueError, RunSpecError):
        return False


def execute_aggregation(
    request: RunRequest, store: Runs, worker: str, trained: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The aggregation rounds of a trained run, resumed from the last finished round; cancelled after a round."""
    from neckhead.control.aggregate import AggregationCancelledError, aggregate

    run_id, run_dir = request.run_id, Path(request.run_dir)
    try:
        fields = check_aggregate(request.aggregate)
        settings, model = _aggregate_inputs(fields)
    except (NeckheadError, ValueError) as exc:
        store.update(run_id, status="failed", error=f"invalid aggregation: {exc}", worker=worker)
        return {"status": "failed", "error": f"invalid aggregation: {exc}"}
    store.update(run_id, status="running", phase="aggregate", worker=worker, attempt_started_at=time.time())
    events, round_s = _progress_log(run_dir, run_id), []

    def on_round(record: Any, reloaded: bool) -> None:
        if not reloaded:
            round_s.append(float(record["rollout_s"]) + float(record["finetune_s"]))
        left = settings.rounds - int(record["round"])
        events.emit(
            "aggregate_round",
            phase="aggregate",
            round=record["round"],
            rounds=settings.rounds,
            reloaded=reloaded,
            new_states=record["new_states"],
            total_states=record["total_states"],
            rollout_head_error_rms_deg=record["rollout_head_error_rms_deg_mean"],
            rollouts_collapsed=record["rollouts_collapsed"],
            states_mse=record["states_mse"],
            heldout_states_mse=record.get("heldout_states_mse"),
            test_rmse=record["test_rmse"],
            eta_s=round(statistics.fmean(round_s) * left, 1) if round_s else None,
        )
        store.update(run_id, aggregate_round=record["round"])

    events.emit("aggregate_start", phase="aggregate", rounds=settings.rounds, settings=fields)
    try:
        with _rounds_off_the_channel():
            result = aggregate(
                run_dir,
                request.data,
                model,
                settings,
                log.info,
                resume=True,
                should_stop=lambda: _cancel_asked(store, run_id),
                on_round=on_round,
            )
    except AggregationCancelledError as exc:
        events.emit("cancelled", phase="aggregate", note=str(exc))
        store.update(run_id, status="cancelled", error=None, note=str(exc))
        return {"status": "cancelled"}
    except NeckheadError as exc:  # a controller that cannot run, a fine-tune that failed
        store.update(run_id, status="failed", error=f"aggregation: {exc}")
        return {"status": "failed", "error": f"aggregation: {exc}"}
    final = Path(result.final_dir)
    write_text_atomic(final / DONE_FILE, json.dumps({"aggregate": fields, "rounds": len(result.rounds)}) + "\n")
    events.emit("aggregated", phase="aggregate", rounds=len(result.rounds), wall_s=round(result.wall_s, 2))
    return _aggregated(request, store, final, result, trained or {})


@contextlib.contextmanager
def _rounds_off_the_channel() -> Iterator[None]:
    """Each round's fine-tuning logs its epochs under the round's directory name (round-k); on the broker's channel
    they would look like runs of their own to the console. This run's aggregate_round events say what a round did;
    the rounds' epochs stay in RUN/aggregate/round-k/progress.jsonl. (A pool process runs one task at a time.)"""
    saved = os.environ.pop("NECKHEAD_BROKER_URL", None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ["NECKHEAD_BROKER_URL"] = saved


def _aggregate_inputs(fields: dict[str, Any]) -> tuple[Any, Any]:
    """(AggregateSettings, the neck model the rollouts run) from checked request fields; the loop's head-range
    clamp is the model's declared range, as `neckhead train --aggregate` in-process has it (neck6d: ±25°, not the
    default ±50°)."""
    from neckhead.biomech.model import load_model
    from neckhead.biomech.registry import model_range
    from neckhead.control.aggregate import AggregateSettings
    from neckhead.simulation.loop import LoopSettings

    fields = dict(fields)
    ref = fields.pop("model", None)
    model = load_model() if ref is None else load_model(Path(ref["mjcf"]), ref["head_body"], ref["base_body"])
    return AggregateSettings(**fields, loop=LoopSettings(head_range_deg=model_range(model).head_deg)), model


def _progress_log(run_dir: Path, run_id: str) -> Any:
    from neckhead.trainer.events import ProgressLog

    run_dir.mkdir(parents=True, exist_ok=True)
    return ProgressLog(run_dir, run_id)


def _aggregated(request: RunRequest, store: Runs, final: Path, result: Any, trained: dict[str, Any]) -> dict[str, Any]:
    registered = None
    try:
        registered = _register(request, final)
    except Exception as exc:  # the model is aggregated and kept: say why it is not in the registry
        with contextlib.suppress(Exception):
            store.update(request.run_id, register_error=str(exc))
    out: dict[str, Any] = {
        "status": "done",
        "metrics": _summary(final),
        "model": str(final),
        "registered": registered,
        "aggregation": {
            "rounds": len(result.rounds),
            "states": result.rounds[-1]["total_states"],
            "rollout_head_error_rms_deg_by_round": [r["rollout_head_error_rms_deg_mean"] for r in result.rounds],
            "wall_s": round(result.wall_s, 2),
        },
    }
    if "wall_s" in trained:
        out["wall_s"] = trained["wall_s"]
    store.update(request.run_id, **out, error=None)
    return out
