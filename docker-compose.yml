# The neckhead stack: `docker compose up -d` (validated statically in `make test`: tests/unit/test_compose.py checks it
# against the compose specification's JSON schema and the project's rules). Secrets come only from the environment:
#   export NECKHEAD_REDIS_PASSWORD=$(openssl rand -hex 24) NECKHEAD_API_KEY=$(openssl rand -hex 24) \
#          NECKHEAD_SIM_TOKEN=$(openssl rand -hex 24)
# One published port (the web front, NECKHEAD_WEB_PORT, default 8080): the viewer at /, the dashboard at /console,
# the services under /api/sim/, /api/console/, /api/inference/. Redis is never published.
# Workers scale: `docker compose up -d --scale datagen-worker=4 --scale train-worker=2`.
name: neckhead

x-neckhead-env: &neckhead-env
  NECKHEAD_ENV: ${NECKHEAD_ENV:-prod}
  # The app's ACL user (infra/redis-entrypoint.sh); the password from the environment (hex: no URL escaping).
  NECKHEAD_BROKER_URL: redis://neckhead:${NECKHEAD_REDIS_PASSWORD:?set NECKHEAD_REDIS_PASSWORD (openssl rand -hex 24)}@redis:6379/0

x-python-build: &python-build
  context: .
  dockerfile: infra/Dockerfile

x-redis-healthy: &redis-healthy
  redis:
    condition: service_healthy

services:
  redis:
    image: redis:7.0-alpine
    entrypoint: ["/usr/local/bin/redis-entrypoint.sh"]
    environment:
      NECKHEAD_REDIS_PASSWORD: ${NECKHEAD_REDIS_PASSWORD:?set NECKHEAD_REDIS_PASSWORD (openssl rand -hex 24)}
    volumes:
      - ./infra/redis.conf:/usr/local/etc/redis/redis.conf:ro
      - ./infra/redis-entrypoint.sh:/usr/local/bin/redis-entrypoint.sh:ro
      - redis-data:/data
    tmpfs:
      - /run/redis
    healthcheck:
      # REDISCLI_AUTH: the password reaches redis-cli through its environment, never its command line.
      test: ["CMD-SHELL", "REDISCLI_AUTH=\"$$NECKHEAD_REDIS_PASSWORD\" redis-cli --no-auth-warning --user neckhead ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  # Pose shards (MuJoCo, no torch). On SIGTERM (remapped to Celery's soft shutdown) a worker lets running shards
  # finish for NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S, then requeues them: stop_grace_period must exceed it, or Docker
  # kills the worker mid-shard.
  datagen-worker:
    build:
      <<: *python-build
      target: datagen
    image: neckhead-datagen:${NECKHEAD_TAG:-latest}
    command: ["worker", "--queue", "datagen", "--loglevel", "INFO"]
    environment:
      <<: *neckhead-env
      NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S: "60"
    volumes:
      - datasets:/data
    depends_on: *redis-healthy
    healthcheck:
      test: ["CMD", "neckhead", "worker", "--queue", "datagen", "--check"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 30s
    stop_signal: SIGTERM
    stop_grace_period: 90s
    deploy:
      replicas: 1
    restart: unless-stopped

  # Training runs (torch, one at a time per worker). Its soft shutdown is short: an interrupted run is requeued and
  # resumes from its last checkpoint elsewhere.
  train-worker:
    build:
      <<: *python-build
      target: trainer
    image: neckhead-trainer:${NECKHEAD_TAG:-latest}
    command: ["worker", "--queue", "train", "--loglevel", "INFO"]
    environment:
      <<: *neckhead-env
      NECKHEAD_TRAIN_SOFT_SHUTDOWN_TIMEOUT_S: "5"
    volumes:
      - datasets:/data
      - runs:/runs
      - models:/models
    depends_on: *redis-healthy
    healthcheck:
      test: ["CMD", "neckhead", "worker", "--queue", "train", "--check"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 60s
    stop_signal: SIGTERM
    stop_grace_period: 30s
    deploy:
      replicas: 1
    restart: unless-stopped

  # One-off job: `docker compose run --rm datagen --grid paper --out /data/paper --workers 0`
  datagen:
    build:
      <<: *python-build
      target: datagen
    image: neckhead-datagen:${NECKHEAD_TAG:-latest}
    entrypoint: ["neckhead", "datagen"]
    command: ["--grid", "small", "--out", "/data/small", "--workers", "0"]
    environment:
      <<: *neckhead-env
    volumes:
      - datasets:/data
    depends_on:
      <<: *redis-healthy
      datagen-worker:
        condition: service_healthy
    profiles: ["jobs"]

  # The inference API (no torch, no MuJoCo in its image), models from the registry volume, behind the web front
  # (its rate limit keys on the client address that the front forwards).
  inference:
    build:
      <<: *python-build
      target: inference
    image: neckhead-inference:${NECKHEAD_TAG:-latest}
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      NECKHEAD_ENV: ${NECKHEAD_ENV:-prod}
      NECKHEAD_API_KEY: ${NECKHEAD_API_KEY:?set NECKHEAD_API_KEY (openssl rand -hex 24)}
      NECKHEAD_MODELS: ${NECKHEAD_MODELS:-sda-fast}
      NECKHEAD_REGISTRY_DIR: /models
      NECKHEAD_DRAIN_TIMEOUT_S: "30"
      NECKHEAD_PROXY_HEADERS: "true"
      # Only the compose network reaches this port (it is not published): the web front's X-Forwarded-For.
      NECKHEAD_FORWARDED_ALLOW_IPS: "*"
    volumes:
      - models:/models
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/v2/health/ready', timeout=3).status != 200)"]
      interval: 5s
      timeout: 5s
      retries: 6
      start_period: 30s
    stop_signal: SIGTERM
    stop_grace_period: 40s
    # Two replicas, as infra/k8s and `neckhead up`. Nothing calls them by this name but the balancers: the web
    # front's resolver gets both addresses and retries a failed request on the other (proxy_next_upstream in
    # infra/web/default.conf.template); the simulation service and the console go through inference-lb.
    deploy:
      replicas: 2
    restart: unless-stopped

  # The replicas behind one name, as `neckhead up`'s inference-lb (the config is its generator's:
  # neckhead.stack.nginx.render_compose_lb_template): passive health (max_fails=1 fail_timeout=5s) and
  # proxy_next_upstream error/timeout/502/503 non_idempotent, so a replica that dies or restarts costs the
  # simulation's controllers and the console a retry, not a failed call. `resolve` re-reads `inference` every 10 s
  # (a replica back on a new address, `--scale inference=N`). Not published.
  inference-lb:
    image: nginxinc/nginx-unprivileged:1.27-alpine
    environment:
      NGINX_ENTRYPOINT_LOCAL_RESOLVERS: "1"
    volumes:
      - ./infra/inference-lb/default.conf.template:/etc/nginx/templates/default.conf.template:ro
    depends_on:
      inference:
        condition: service_healthy
    healthcheck:
      # Ready once a request through it reaches a ready replica (as `up` probes its inference-lb).
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/v2/health/ready"]
      interval: 5s
      timeout: 3s
      retries: 6
    stop_signal: SIGQUIT
    stop_grace_period: 10s
    restart: unless-stopped

  # The simulation service: sessions of the closed loop streamed to the viewer; its controllers call the inference API.
  simulation:
    build:
      <<: *python-build
      target: simulation
    image: neckhead-simulation:${NECKHEAD_TAG:-latest}
    command: ["sim", "--host", "0.0.0.0", "--port", "8100"]
    environment:
      NECKHEAD_ENV: ${NECKHEAD_ENV:-prod}
      NECKHEAD_SIM_TOKEN: ${NECKHEAD_SIM_TOKEN:?set NECKHEAD_SIM_TOKEN (openssl rand -hex 24)}
      NECKHEAD_SIM_CONTROLLERS: '{"sda": "http://inference-lb:8000/sda-fast"}'
    depends_on:
      inference-lb:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8100/v1/health/ready', timeout=3).status != 200)"]
      interval: 5s
      timeout: 5s
      retries: 6
      start_period: 30s
    stop_signal: SIGTERM
    stop_grace_period: 20s
    restart: unless-stopped

  # The console: REST + SSE over both queues, the datasets, the runs and the registry. Its one health route
  # (/v1/health) serves as readiness until it has /v1/health/live and /v1/health/ready like the others.
  console:
    build:
      <<: *python-build
      target: console
    image: neckhead-console:${NECKHEAD_TAG:-latest}
    command: ["console"]
    environment:
      <<: *neckhead-env
      NECKHEAD_API_KEY: ${NECKHEAD_API_KEY:?set NECKHEAD_API_KEY (openssl rand -hex 24)}
      NECKHEAD_HOST: 0.0.0.0
      NECKHEAD_CONSOLE_PORT: "8090"
      NECKHEAD_DATA_ROOT: /data
      NECKHEAD_RUNS_ROOT: /runs
      NECKHEAD_REGISTRY_DIR: /models
      NECKHEAD_INFERENCE_URL: http://inference-lb:8000
    volumes:
      - datasets:/data
      - runs:/runs
      - models:/models
    depends_on:
      <<: *redis-healthy
      inference-lb:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8090/v1/health', timeout=3).status != 200)"]
      interval: 5s
      timeout: 5s
      retries: 6
      start_period: 20s
    stop_signal: SIGTERM
    stop_grace_period: 20s
    restart: unless-stopped

  # The web front: the built app and the reverse proxy, the one published port.
  web:
    build:
      context: .
      dockerfile: infra/web/Dockerfile
    image: neckhead-web:${NECKHEAD_TAG:-latest}
    ports:
      - "${NECKHEAD_WEB_PORT:-8080}:8080"
    depends_on:
      simulation:
        condition: service_healthy
      console:
        condition: service_healthy
      inference:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 3s
      retries: 6
    restart: unless-stopped

volumes:
  datasets:
  models:
  runs:
  redis-data:
