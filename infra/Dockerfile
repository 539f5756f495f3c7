# syntax=docker/dockerfile:1
# One image per service, one target each, from python:3.11-slim; each installs only its own extras:
#   docker build -f infra/Dockerfile --target inference -t neckhead-inference .
# targets: datagen (farm worker + coordinator), trainer (train worker), inference (no torch, no MuJoCo), simulation,
# console. The web front (static files + reverse proxy) is infra/web/Dockerfile.
FROM python:3.11-slim AS python-base
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN useradd --create-home --uid 10001 neckhead && mkdir -p /data /models /runs \
    && chown neckhead /data /models /runs
WORKDIR /app
COPY pyproject.toml README.md ./
COPY services ./services

# The data farm: Celery + Redis, the physics (MuJoCo, DAQP, scipy), datasets on S3 too. No torch.
FROM python-base AS datagen
RUN pip install ".[datagen,s3]"
USER neckhead
ENTRYPOINT ["neckhead"]
CMD ["worker", "--queue", "datagen"]

# The train worker: torch (CPU wheels unless TORCH_INDEX_URL says otherwise) and the farm's Celery stack; the
# physics comes with it because closed-loop aggregation (`--aggregate`) runs the loop.
FROM python-base AS trainer
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN pip install --extra-index-url "${TORCH_INDEX_URL}" ".[datagen,trainer,s3]"
USER neckhead
ENTRYPOINT ["neckhead"]
CMD ["worker", "--queue", "train"]

# The inference API: FastAPI + ONNX Runtime, and s3fs for a registry on s3:// (no torch, no MuJoCo, no scipy:
# tests/integration/infra/test_inference_extra.py holds it).
FROM python-base AS inference
RUN pip install ".[inference,s3]"
USER neckhead
EXPOSE 8000
ENTRYPOINT ["neckhead"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]

# The simulation service: the closed loop (physics) streamed over WebSockets; controllers call the inference API.
FROM python-base AS simulation
RUN pip install ".[sim]"
USER neckhead
EXPOSE 8100
ENTRYPOINT ["neckhead"]
CMD ["sim", "--host", "0.0.0.0", "--port", "8100"]

# The console: REST + SSE over both queues, the registry and the run files.
FROM python-base AS console
RUN pip install ".[console,s3]"
USER neckhead
EXPOSE 8090
ENTRYPOINT ["neckhead"]
CMD ["console"]
