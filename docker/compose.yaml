# SigmaQ, single node: one service process with its embedded SQLite and artifact directory
# on a named volume. Build the image first (`make image`: no registry, no network inside the
# build), then start it from the repository root with
#
#     SIGMAQ_API_KEYS=change-me docker compose -p sigmaq -f docker/compose.yaml up -d
#
# (`docker-compose` works the same). SIGMAQ_API_KEYS is required: the service binds 0.0.0.0
# inside the container and refuses to do so without a key, and compose refuses to start when
# the variable is unset. Two optional variables are read by compose itself, not by the
# service: SIGMAQ_IMAGE (default sigmaq:latest) and SIGMAQ_HOST_PORT (the port published on
# 127.0.0.1, default 8000). The project is named by -p, not by a top-level `name:`, which
# Debian's docker-compose 1.29 rejects; the volume is <project>_sigmaq-data.
# `--build` instead builds from the sources with the default base image, which needs a
# registry and the package index.
#
# Scale-out (later, NOT implemented yet, so nothing of it is configured here): the job
# executor is an interface; the scale-out setup will submit jobs to a Dask distributed
# cluster, keep artifacts on shared storage (fsspec URLs) and metadata in PostgreSQL. Until
# those executors exist, run exactly one replica of this service per volume: SQLite and the
# artifact directory are not meant to be shared between nodes.
services:
  sigmaq:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ${SIGMAQ_IMAGE:-sigmaq:latest}
    environment:
      SIGMAQ_API_KEYS: ${SIGMAQ_API_KEYS:?set SIGMAQ_API_KEYS to one or more API keys}
    ports:
      - "127.0.0.1:${SIGMAQ_HOST_PORT:-8000}:8000"
    volumes:
      - sigmaq-data:/data
    # A small init as PID 1 forwards SIGTERM and reaps job workers whose parent has gone.
    init: true
    # On SIGTERM uvicorn drains in-flight requests and waits for running jobs; a solve still
    # running after the grace period is killed and reported failed ("interrupted by a
    # restart") when the service starts again, so nothing acknowledged is lost.
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  sigmaq-data:
