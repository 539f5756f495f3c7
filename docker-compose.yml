# Local deployment of the neckhead stack. Validate with `docker compose config`; without a Docker engine the same
# services run as processes (`neckhead worker`, `neckhead datagen ...`). Redis is never published to the host.
name: neckhead

x-neckhead-env: &neckhead-env
  NECKHEAD_ENV: ${NECKHEAD_ENV:-dev}
  NECKHEAD_BROKER_URL: redis://redis:6379/0

services:
  redis:
    image: redis:7.0-alpine
    command: ["redis-server", "/usr/local/etc/redis/redis.conf"]
    volumes:
      - ./infra/redis.conf:/usr/local/etc/redis/redis.conf:ro
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  datagen-worker:
    build:
      context: .
      dockerfile: infra/Dockerfile
      args:
        EXTRAS: datagen
    command: ["worker", "--loglevel", "INFO"]
    environment:
      <<: *neckhead-env
    volumes:
      - datasets:/data
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "neckhead", "worker", "--check"]
      interval: 10s
      timeout: 5s
      retries: 6
    stop_signal: SIGTERM
    stop_grace_period: 70s
    deploy:
      replicas: 1
    restart: unless-stopped

  # One-off job: `docker compose run --rm datagen --grid paper --out /data/paper --workers 0`
  datagen:
    build:
      context: .
      dockerfile: infra/Dockerfile
      args:
        EXTRAS: datagen
    entrypoint: ["neckhead", "datagen"]
    command: ["--grid", "small", "--out", "/data/small", "--workers", "0"]
    environment:
      <<: *neckhead-env
    volumes:
      - datasets:/data
    depends_on:
      redis:
        condition: service_healthy
      datagen-worker:
        condition: service_healthy
    profiles: ["jobs"]

  # The inference API (no torch in its image), models from the registry volume. It runs as prod, so it refuses to
  # start unless NECKHEAD_API_KEY is set in the environment (a compose-level `:?` would block every other service).
  inference:
    build:
      context: .
      dockerfile: infra/Dockerfile
      args:
        EXTRAS: inference
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      NECKHEAD_ENV: ${NECKHEAD_ENV:-prod}
      NECKHEAD_API_KEY: ${NECKHEAD_API_KEY:-}
      NECKHEAD_MODELS: ${NECKHEAD_MODELS:-sda-fast}
      NECKHEAD_REGISTRY_DIR: /models
      NECKHEAD_DRAIN_TIMEOUT_S: "30"
    volumes:
      - models:/models
    ports:
      - "${NECKHEAD_INFERENCE_PORT:-8000}:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/v2/health/ready', timeout=3).status != 200)"]
      interval: 5s
      timeout: 5s
      retries: 6
      start_period: 30s
    stop_signal: SIGTERM
    stop_grace_period: 40s
    restart: unless-stopped

volumes:
  datasets:
  models:
