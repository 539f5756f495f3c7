"""execute_run: one training run as a worker runs it, framework-free (no Celery here), idempotent.

At-least-once delivery, exactly-once effect: a run delivered again (its worker died, its time limit passed) resumes
from the run directory's last checkpoint and ends with the weights an unbroken run would have; a finished run is
reported again without training; a run cancelled by `neckhead train cancel` stops at its next checkpoint and a
resubmission with resume continues it. The trainer (torch) is imported when a run starts, never at import.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import Any

from neckhead.atomic import write_text_atomic
from neckhead.trainer_service.runs import Runs
from neckhead.trainer_service.spec import RunRequest

UNSTARTED = {"config.json", "progress.jsonl"}
"""What a run directory holds when its first attempt died before its first checkpoint: cleared, then a fresh start."""
REGISTERED_FILE = "registered.json"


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
    version = Registry(Path(request.register_dir)).register(run_dir, name)
    ref = f"{version.name}@v{version.version}"
    write_text_atomic(marker, json.dumps({"ref": ref, "registry": request.register_dir}) + "\n")
    return ref


def _summary(run_dir: Path) -> dict[str, Any]:
    metrics: dict[str, Any] = json.loads((run_dir / "metrics.json").read_text())
    return {k: v for k, v in metrics.items() if isinstance(v, int | float | str | bool | dict | type(None))}


def execute_run(request: RunRequest, store: Runs, worker: str, max_attempts: int) -> dict[str, Any]:
    """Run (or resume, or report) one training run; returns its final record fields."""
    from neckhead.trainer.config import ConfigError, preset_config
    from neckhead.trainer.loop import RunCancelledError, TrainingError
    from neckhead.trainer.run import train_run

    run_id, run_dir = request.run_id, Path(request.run_dir)
    attempt = store.begin_attempt(run_id)
    if attempt > max_attempts:
        reason = f"its worker died {attempt - 1} time(s) (out of memory? killed?); resubmit it to resume"
        store.update(run_id, status="failed", error=reason, worker=worker)
        return {"status": "failed", "error": reason}
    if (run_dir / "model.json").is_file() and (run_dir / "metrics.json").is_file():
        registered = _register(request, run_dir)
        again: dict[str, Any] = {
            "status": "done",
            "metrics": _summary(run_dir),
            "model": str(run_dir),
            "registered": registered,
        }
        store.update(run_id, **again, worker=worker)
        return again
    if _cancel_asked(store, run_id):
        store.update(run_id, status="cancelled", worker=worker, error=None)
        return {"status": "cancelled"}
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
