# Dask's configuration in the image (installed as /opt/sigmaq/etc/dask/sigmaq.yaml, a folder
# Dask reads at start), for the scheduler and workers of docker/compose.cluster.yaml and the
# nodes' clients. The same settings as service.dask_worker.WORKER_CONFIG (README, "A Dask
# cluster"): Dask's MALLOC_TRIM_THRESHOLD_ made a partition count take 1.5x the CPU in a
# worker, and the profiler samples every task thread's stack every 10 ms.
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
  worker:
    profile:
      enabled: false
