"""Prometheus metrics of the service and its process, in one registry per app.

Requests and their latencies, jobs by status and the queue length, job durations and queue
waits, and the process and garbage-collector collectors. A registry per app (not the
process-global default) lets several apps live in one process (tests) without clashing metric
names. Job counts are read from the store at scrape time, so they count the work of every
worker process. The job duration and queue wait histograms are observed by the executor when
a job ends (:meth:`Metrics.observe_job`), from the times the worker wrote into the job's row:
the worker may be another process, with no registry.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from datetime import datetime

from prometheus_client import (
    CollectorRegistry,
    Counter,
    GCCollector,
    Histogram,
    ProcessCollector,
    generate_latest,
)
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.store import JobRow, Store

__all__ = ["JOB_SECONDS_BUCKETS", "Metrics", "MetricsMiddleware"]

JOB_SECONDS_BUCKETS = (0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600, 1800, 3600)
"""Histogram buckets of job durations and queue waits, seconds: an inline-sized fit takes
tens of milliseconds, a boiler sweep about a minute, a large solve can take an hour."""


class _JobCollector(Collector):
    def __init__(self, store: Store) -> None:
        self._store = store

    def collect(self) -> Iterator[GaugeMetricFamily]:
        counts = self._store.job_counts()
        jobs = GaugeMetricFamily("sigmaq_jobs", "Jobs by status.", labels=["status"])
        for status, n in sorted(counts.items()):
            jobs.add_metric([status], n)
        yield jobs
        yield GaugeMetricFamily(
            "sigmaq_queue_length", "Jobs waiting for a worker.", value=counts["queued"]
        )


class Metrics:
    """The app's metrics and their registry."""

    def __init__(self, store: Store) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "sigmaq_http_requests",
            "HTTP requests by method, route template and status code.",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "sigmaq_http_request_duration_seconds",
            "HTTP request latency in seconds, by method and route template.",
            ["method", "route"],
            registry=self.registry,
        )
        self.job_duration = Histogram(
            "sigmaq_job_duration_seconds",
            "Time from a worker picking a job up to its end, seconds, by job kind and outcome.",
            ["kind", "status"],
            buckets=JOB_SECONDS_BUCKETS,
            registry=self.registry,
        )
        self.queue_wait = Histogram(
            "sigmaq_job_queue_wait_seconds",
            "Time a job waited for a worker, seconds, by job kind.",
            ["kind"],
            buckets=JOB_SECONDS_BUCKETS,
            registry=self.registry,
        )
        self.registry.register(_JobCollector(store))
        ProcessCollector(registry=self.registry)
        GCCollector(registry=self.registry)

    def observe_job(self, job: JobRow) -> None:
        """Record an ended job's queue wait and duration (a job that never started: neither)."""
        if job.started_at is None:
            return
        started = datetime.fromisoformat(job.started_at)
        waited = (started - datetime.fromisoformat(job.created_at)).total_seconds()
        self.queue_wait.labels(job.kind).observe(max(waited, 0.0))
        if job.finished_at is not None:
            ran = (datetime.fromisoformat(job.finished_at) - started).total_seconds()
            self.job_duration.labels(job.kind, job.status).observe(max(ran, 0.0))

    def render(self) -> bytes:
        """The Prometheus text exposition of every metric."""
        return generate_latest(self.registry)


class MetricsMiddleware:
    """ASGI middleware that counts and times every HTTP request by its route template.

    The labelled children of the two metrics are cached per (method, template, status):
    ``labels()`` takes the metric's lock and builds its key on every call, a noticeable
    share of a short request such as ``act``. The cache holds one entry per label set the
    metrics already hold, so it grows no faster than they do.
    """

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics
        self._children: dict[tuple[str, str, int], tuple[Counter, Histogram]] = {}

    def _record(self, method: str, template: str, status: int, seconds: float) -> None:
        key = (method, template, status)
        children = self._children.get(key)
        if children is None:
            children = (
                self.metrics.requests.labels(method, template, str(status)),
                self.metrics.latency.labels(method, template),
            )
            self._children[key] = children
        count, latency = children
        count.inc()
        latency.observe(seconds)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on and record its status and duration."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def record_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, record_status)
        finally:
            route = scope.get("route")
            # The template (/v1/datasets/{dataset_id}), not the path, keeps label sets small.
            template = getattr(route, "path", None) or "unmatched"
            self._record(scope["method"], template, status, time.perf_counter() - start)
