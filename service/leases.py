"""A node's side of job leases: renew its own, fail the jobs of nodes that stopped.

With PostgreSQL several API nodes share one database. Each node has an id (``node_id``
setting, else random per start) and holds a lease on every job it accepted
(:mod:`service.store.leases`). :class:`LeaseKeeper` is a thread in the node that, every
``heartbeat_seconds``, renews those leases and fails every job whose lease ran out, with a
reason naming the node and its last heartbeat. Time bound: a node that dies has its jobs
failed by the others at most ``lease_seconds + heartbeat_seconds`` after its last heartbeat
(plus the clock difference between the nodes).

With SQLite there is one node (the data directory's lock), so there is nothing to watch:
start-up recovery fails whatever a previous process left unfinished, as before leases.
"""

from __future__ import annotations

import logging
import secrets
import threading
from typing import Any

from service.artifact_store import ArtifactStore
from service.errors import problem
from service.leftovers import discard_interrupted
from service.store import Store

__all__ = ["LeaseKeeper", "new_node_id", "node_lost"]

logger = logging.getLogger("sigmaq.service")


def new_node_id() -> str:
    """A random node id, e.g. ``nd_3f9a0c2e1b7d4a65``."""
    return f"nd_{secrets.token_hex(8)}"


def node_lost(owner: str | None, heartbeat_at: str | None) -> dict[str, Any]:
    """The error of a job whose node stopped renewing its lease (503: resubmitting works)."""
    if owner is None:
        detail = "no node holds this job (it was left by a SigmaQ without leases)"
    else:
        detail = f"node {owner} stopped heartbeating at {heartbeat_at}"
    return problem(
        503,
        "job-interrupted",
        "Job interrupted",
        f"{detail}; resubmit the request to run it again",
    )


def expire_and_discard(store: Store, artifacts: ArtifactStore) -> list[str]:
    """Fail the jobs whose lease ran out, and remove their model and policy artifacts."""
    failed = store.expire_leases(node_lost)
    if failed:
        logger.warning("failed %d job(s) of stopped node(s): %s", len(failed), failed)
        discard_interrupted(store, artifacts, failed)
    return failed


class LeaseKeeper:
    """The node's heartbeat thread (started and stopped with the app's lifespan).

    Args:
        store: The node's store (its ``node_id`` and ``lease_seconds`` are the lease's).
        artifacts: The artifact store (shared by the nodes).
        heartbeat_seconds: Seconds between two beats.
    """

    def __init__(self, store: Store, artifacts: ArtifactStore, heartbeat_seconds: float) -> None:
        self._store = store
        self._artifacts = artifacts
        self._interval = heartbeat_seconds
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sigmaq-leases", daemon=True)

    def beat(self) -> None:
        """Renew this node's leases, then fail the jobs of nodes whose leases ran out."""
        self._store.renew_leases()
        expire_and_discard(self._store, self._artifacts)

    def _run(self) -> None:
        while not self._stop.wait(self._interval):
            try:
                self.beat()
            except Exception:
                # The database may be away for a moment; the next beat tries again, and the
                # lease outlasts two missed beats (settings check it).
                logger.exception("lease heartbeat failed")

    def start(self) -> None:
        """Start beating in the background."""
        self._thread.start()

    def stop(self) -> None:
        """Stop beating and wait for the thread (at most one beat's time)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=self._interval + 30.0)
