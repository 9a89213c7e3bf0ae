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

__all__ = ["ExecutorDep", "Page", "PageDep", "SettingsDep", "StoreDep"]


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
    offset: Annotated[int, Query(ge=0, description="Items to skip.", examples=[0])] = 0,
    limit: Annotated[
        int, Query(ge=1, le=500, description="Largest number of items to return.", examples=[50])
    ] = 50,
) -> Page:
    return Page(offset=offset, limit=limit)


StoreDep = Annotated[Store, Depends(_store)]
SettingsDep = Annotated[Settings, Depends(_settings)]
ExecutorDep = Annotated[JobExecutor, Depends(_executor)]
PageDep = Annotated[Page, Depends(_page)]
