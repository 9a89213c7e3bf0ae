"""Prometheus metrics: requests, latencies, jobs and queue length, in one registry per app.

A registry per app (not the process-global default) lets several apps live in one process
(tests) without clashing metric names. Job figures are read from the store at scrape time, so
they count the work of every worker process.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.store import Store

__all__ = ["Metrics", "MetricsMiddleware"]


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
        self.registry.register(_JobCollector(store))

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
