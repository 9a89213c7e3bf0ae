"""``Annotated`` dependency aliases for the route handlers (state set up by ``create_app``).

The accessors are ``async`` so that FastAPI calls them on the event loop instead of sending
each one through its thread pool.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Query, Request

from service.executor import JobExecutor
from service.settings import Settings
from service.store import Store

__all__ = ["MAX_OFFSET", "ExecutorDep", "Page", "PageDep", "SettingsDep", "StoreDep"]

MAX_OFFSET = 1_000_000_000
"""Largest ``offset`` of a list endpoint: far beyond any store, far below SQLite's 64-bit range."""


async def _store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


async def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def _executor(request: Request) -> JobExecutor:
    executor: JobExecutor = request.app.state.executor
    return executor


@dataclass(frozen=True)
class Page:
    """Pagination of a list endpoint: skip ``offset`` items, return at most ``limit``."""

    offset: int
    limit: int


def _page(
    offset: Annotated[
        int,
        Query(ge=0, le=MAX_OFFSET, description="Items to skip (at most 10⁹).", examples=[0]),
    ] = 0,
    limit: Annotated[
        int, Query(ge=1, le=500, description="Largest number of items to return.", examples=[50])
    ] = 50,
) -> Page:
    return Page(offset=offset, limit=limit)


StoreDep = Annotated[Store, Depends(_store)]
SettingsDep = Annotated[Settings, Depends(_settings)]
ExecutorDep = Annotated[JobExecutor, Depends(_executor)]
PageDep = Annotated[Page, Depends(_page)]
