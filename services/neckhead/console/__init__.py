"""The console: the farm's and the trainer's dashboard backend (`neckhead console`), FastAPI, torch- and MuJoCo-free.

settings  ConsoleSettings (NECKHEAD_*): storage roots, broker, inference API, admin key, env, web_dir
errors    RFC 9457 problem+json for every error
farm      datasets in storage and the data farm's live figures (Redis or the embedded SQLite), read-only
hub       server push: trainer events (Redis channel + the runs' progress.jsonl), job figures, broker health;
          reconnects with backoff and catches up from storage when the broker returns
jobs      datagen jobs started from the console (a `neckhead datagen` coordinator process per job)
app       the routes (REST + SSE `GET /v1/events`), the admin guard, `/console` (web/dist)
"""
