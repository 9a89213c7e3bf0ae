# SigmaQ, scaled out: two API nodes on one PostgreSQL database and one Dask cluster (a
# scheduler and two workers), artifacts on a volume that every node and worker mounts.
# Build the image first (`make image`), then from the repository root:
#
#     SIGMAQ_API_KEYS=change-me POSTGRES_PASSWORD=change-me \
#         docker compose -p sigmaq-cluster -f docker/compose.cluster.yaml up -d
#
# The nodes publish 127.0.0.1:8001 and :8002 (SIGMAQ_HOST_PORT_1/_2); put a load balancer in
# front of them. To use an existing cluster and database instead, start only the API nodes and
# point them elsewhere: SIGMAQ_DATABASE_URL=postgresql://user:pw@db-host/sigmaq,
# SIGMAQ_DASK_SCHEDULER=tcp://scheduler-host:8786, SIGMAQ_ARTIFACTS_URL=s3://bucket/sigmaq (or
# any fsspec URL that every node and worker can reach).
#
# Not runnable on this branch alone: the service reads the database URL, executor and
# scheduler variables once the PostgreSQL store and the Dask executor are merged, and the
# artifacts URL once service/tasks.py writes through service/artifact_store.py. Until then
# each node keeps its artifacts in its own /data.
#
# The workers run the same image (SigmaQ's tasks import `core` and `service`), so a job needs
# nothing the image lacks. Dask comes from the image's `dask` extra (branch dask-exec).
x-sigmaq: &sigmaq
  image: ${SIGMAQ_IMAGE:-sigmaq:latest}
  init: true
  restart: unless-stopped
  volumes:
    - artifacts:/artifacts
  environment:
    SIGMAQ_API_KEYS: ${SIGMAQ_API_KEYS:?set SIGMAQ_API_KEYS to one or more API keys}
    SIGMAQ_DATABASE_URL: postgresql://sigmaq:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/sigmaq
    SIGMAQ_EXECUTOR: dask
    SIGMAQ_DASK_SCHEDULER: tcp://scheduler:8786
    SIGMAQ_ARTIFACTS_URL: file:///artifacts
  depends_on:
    - postgres
    - scheduler

x-worker: &worker
  image: ${SIGMAQ_IMAGE:-sigmaq:latest}
  init: true
  restart: unless-stopped
  entrypoint: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1"]
  volumes:
    - artifacts:/artifacts
  environment:
    SIGMAQ_ARTIFACTS_URL: file:///artifacts
  depends_on:
    - scheduler

services:
  api-1:
    <<: *sigmaq
    ports:
      - "127.0.0.1:${SIGMAQ_HOST_PORT_1:-8001}:8000"
    stop_grace_period: 30s

  api-2:
    <<: *sigmaq
    ports:
      - "127.0.0.1:${SIGMAQ_HOST_PORT_2:-8002}:8000"
    stop_grace_period: 30s

  postgres:
    image: ${SIGMAQ_POSTGRES_IMAGE:-postgres:16}
    restart: unless-stopped
    environment:
      POSTGRES_USER: sigmaq
      POSTGRES_DB: sigmaq
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - postgres:/var/lib/postgresql/data

  scheduler:
    image: ${SIGMAQ_IMAGE:-sigmaq:latest}
    init: true
    restart: unless-stopped
    entrypoint: ["dask", "scheduler", "--port", "8786", "--dashboard-address", ":8787"]

  worker-1:
    <<: *worker

  worker-2:
    <<: *worker

volumes:
  artifacts:
  postgres:
