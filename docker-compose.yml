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

volumes:
  datasets:
