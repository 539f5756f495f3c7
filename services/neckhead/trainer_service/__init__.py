"""The trainer service: training (and aggregation) runs as Celery tasks on their own queue, `neckhead.train`.

    settings  TrainServiceSettings (NECKHEAD_*): broker, queue, the long tasks' time limits, the visibility timeout
    runs      the bookkeeping (Redis, or SQLite beside the embedded broker): run records, cancel flags, attempts,
              heartbeats of the train workers; torch-free, so the console reads it
    spec      a run request (data, run directory, config, registration) checked before it is sent; torch-free
    submit    send a run to the queue (`neckhead train --submit`, the console); torch-free
    app       the Celery app of the queue (JSON only, acks_late, reject_on_worker_lost, prefetch 1)
    core      execute_run: the plain function a worker runs (imports the trainer, i.e. torch, when called)
    tasks     the thin Celery tasks over `core`

A run is idempotent: a redelivered task resumes from the run directory's last checkpoint, and a finished run is
reported again without training (docs/architecture.md §6).
"""
