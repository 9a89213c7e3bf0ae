"""The progress bar of ``sigmaq solve``: the stage, a bar and an ETA, drawn by rich.

Only on a terminal: with ``--quiet``, or when stderr is a file or a pipe (a script, CI), the
CLI prints no progress at all. The stages are :mod:`core.stages`' names. Two phases share one
bar: the fit, whose unit is rows read (the log's length is unknown until the first pass ends,
so the grid pass has no total and no ETA; the counting pass knows it from there), and the
solve, whose unit is the fraction that :func:`core.pipeline.solve_model` reports, from which
rich estimates the time remaining.
"""

from __future__ import annotations

from types import TracebackType
from typing import TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from core.stages import COUNT, GRID, READ

__all__ = ["RunProgress"]

_FIT_STAGES = frozenset({READ, GRID, COUNT})


class RunProgress:
    """Stage, bar and ETA of one run; a context manager, inert when disabled.

    Args:
        console: Where to draw; None draws nothing (every method is then a no-op).
    """

    def __init__(self, console: Console | None) -> None:
        self._bar: Progress | None = None
        self._task: TaskID | None = None
        self._rows_total: int | None = None
        self._rows = 0
        self._solving = False
        if console is not None:
            self._bar = Progress(
                TextColumn("[bold]{task.description:<18}"),
                BarColumn(),
                TextColumn("{task.fields[detail]:>14}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=console,
                transient=False,
            )

    @classmethod
    def for_stream(cls, stream: TextIO, *, quiet: bool) -> RunProgress:
        """A bar on ``stream`` if it is a terminal and not ``quiet``, else an inert one."""
        on_tty = bool(getattr(stream, "isatty", lambda: False)())
        return cls(Console(file=stream) if on_tty and not quiet else None)

    def __enter__(self) -> RunProgress:
        if self._bar is not None:
            self._bar.start()
            self._task = self._bar.add_task(READ, total=None, detail="")
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if self._bar is not None:
            self._bar.stop()

    def stage(self, name: str) -> None:
        """Show that stage ``name`` begins (drawn at once, so that no stage goes unseen)."""
        if self._bar is None or self._task is None:
            return
        self._bar.refresh()  # the previous stage's last figures, before they are replaced
        if name == COUNT and self._rows:
            # The grid pass has read the whole log: now the count pass has a total.
            self._rows_total = self._rows
        if name in _FIT_STAGES:
            self._bar.reset(self._task, total=self._rows_total, description=name, detail="")
        elif not self._solving:
            self._solving = True
            self._bar.reset(self._task, total=1.0, description=name, detail="0 %")
        else:
            self._bar.update(self._task, description=name)
        self._bar.refresh()

    def fit(self, stage: str, rows: int) -> None:
        """A fit pass has read ``rows`` rows (``fit_model``'s progress callback)."""
        self._rows = rows
        if self._bar is not None and self._task is not None:
            self._bar.update(self._task, completed=rows, detail=f"{rows} rows")

    def solve(self, fraction: float, iteration: int, residual: float) -> None:
        """The solve is ``fraction`` done (``solve_model``'s progress callback)."""
        if self._bar is not None and self._task is not None:
            self._bar.update(self._task, completed=fraction, detail=f"{100 * fraction:.0f} %")
