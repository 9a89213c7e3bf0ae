"""Helpers every benchmark script shares: the environment banner and a timer.

Scripts run as ``.venv/bin/python bench/X.py`` from the repository root; they put the root on
``sys.path`` themselves (the package is not necessarily installed into the venv).
"""

from __future__ import annotations

import os
import platform
import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
import scipy

T = TypeVar("T")


def print_environment(title: str) -> None:
    """Print what the figures depend on: versions, CPU count, machine."""
    print(f"# {title}")
    print(
        f"# python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"CPUs {os.cpu_count()} (usable {len(os.sched_getaffinity(0))}), {platform.machine()}, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}"
    )
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"# load average {load} (the machine is shared: wall times inflate under load, CPU "
        "times of this process much less)"
    )


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """Run ``fn`` once; return its result and the wall time in seconds."""
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def timed2(fn: Callable[[], T]) -> tuple[T, float, float]:
    """Run ``fn`` once; return its result, the wall time and this process's CPU time (s)."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    x = np.asarray(values, dtype=np.float64)
    se = float(x.std(ddof=1) / np.sqrt(x.size)) if x.size > 1 else 0.0
    return float(x.mean()), se


def peak_rss_mib() -> float:
    """High-water RSS of this process image (VmHWM), in MiB.

    Not ``ru_maxrss``: that survives ``exec``, so a child started by ``subprocess`` would
    report its parent's peak when the parent's was larger.
    """
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
