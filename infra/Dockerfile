# One image per service, chosen by the EXTRAS build argument (the inference image gets no torch, ...).
#   docker build -f infra/Dockerfile --build-arg EXTRAS=datagen -t neckhead-datagen .
FROM python:3.11-slim AS base
ARG EXTRAS=datagen
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY services ./services
RUN pip install ".[${EXTRAS}]" && useradd --create-home --uid 10001 neckhead && mkdir -p /data /models \
    && chown neckhead /data /models
USER neckhead
ENTRYPOINT ["neckhead"]
