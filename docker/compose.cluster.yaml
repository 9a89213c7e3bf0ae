# SigmaQ, scaled out: two API nodes on one PostgreSQL database and one Dask cluster (a
# scheduler and two workers), the data directory on one volume that every node and worker
# mounts at /data. Build the two images first (no registry, no network inside the builds:
# `make image postgres-image`), then from the repository root:
#
#     SIGMAQ_API_KEYS=change-me POSTGRES_PASSWORD=change-me \
#         docker compose -p sigmaq-cluster -f docker/compose.cluster.yaml up -d
#
# (`docker-compose` takes the same arguments). The nodes publish 127.0.0.1:8001 and :8002
# (SIGMAQ_HOST_PORT_1/_2); put a load balancer in front of them. Compose itself reads
# SIGMAQ_IMAGE (default sigmaq:latest), SIGMAQ_POSTGRES_IMAGE (default sigmaq-postgres:latest)
# and the two host ports; POSTGRES_PASSWORD goes into a URL, so keep it URL-safe (letters,
# digits, - . _ ~).
#
# To use an existing cluster and database instead, run only the nodes (the image, with
# /data on storage that the workers mount at the same path) with
# SIGMAQ_DATABASE_URL=postgresql://user:pw@db-host/sigmaq, SIGMAQ_EXECUTOR=dask and
# SIGMAQ_DASK_SCHEDULER=tcp://scheduler-host:8786.
#
# Why these pieces: a job runs on a worker, which reads its inputs from and writes its
# artifacts to /data, so nodes and workers share that volume at the same path; the job's state
# is in PostgreSQL, whose URL the node hands to the worker with the job. The workers run the
# same image (SigmaQ's tasks import `core` and `service`) with one thread each, so that a
# worker's ingest memory limit applies (service/dask_worker.py). Each node holds leases on the
# jobs it accepted; a node that stops has its jobs failed by the other within lease +
# heartbeat (12 s by default).
x-image: &image
  image: ${SIGMAQ_IMAGE:-sigmaq:latest}
  init: true
  restart: unless-stopped

x-node: &node
  <<: *image
  volumes:
    - data:/data
  depends_on:
    postgres:
      condition: service_healthy
    scheduler:
      condition: service_healthy
  # On SIGTERM a node cancels its running jobs and waits for them (at most 30 s).
  stop_grace_period: 40s

x-node-env: &node-env
  SIGMAQ_API_KEYS: ${SIGMAQ_API_KEYS:?set SIGMAQ_API_KEYS to one or more API keys}
  SIGMAQ_DATABASE_URL: postgresql://sigmaq:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/sigmaq
  SIGMAQ_EXECUTOR: dask
  SIGMAQ_DASK_SCHEDULER: tcp://scheduler:8786

x-worker: &worker
  <<: *image
  entrypoint: ["dask"]
  command: ["worker", "tcp://scheduler:8786", "--nthreads", "1", "--nworkers", "1", "--no-dashboard"]
  volumes:
    - data:/data
  # The image's health check asks the API's /healthz, which a worker does not serve; the
  # scheduler sees whether a worker is alive.
  healthcheck:
    disable: true
  depends_on:
    scheduler:
      condition: service_healthy

services:
  api-1:
    <<: *node
    environment:
      <<: *node-env
      SIGMAQ_NODE_ID: api-1
    ports:
      - "127.0.0.1:${SIGMAQ_HOST_PORT_1:-8001}:8000"

  api-2:
    <<: *node
    environment:
      <<: *node-env
      SIGMAQ_NODE_ID: api-2
    ports:
      - "127.0.0.1:${SIGMAQ_HOST_PORT_2:-8002}:8000"

  postgres:
    image: ${SIGMAQ_POSTGRES_IMAGE:-sigmaq-postgres:latest}
    restart: unless-stopped
    environment:
      POSTGRES_USER: sigmaq
      POSTGRES_DB: sigmaq
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "sigmaq-postgres", "ready"]
      interval: 2s
      timeout: 5s
      retries: 30

  scheduler:
    <<: *image
    entrypoint: ["dask"]
    command: ["scheduler", "--port", "8786", "--no-dashboard"]
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 4)"]
      interval: 2s
      timeout: 5s
      retries: 30

  worker-1:
    <<: *worker

  worker-2:
    <<: *worker

volumes:
  data:
  postgres:
