"""The machine a figure was measured on: CPU model, cores, library versions.

Wall times and instruction counts are stated with the machine that measured them; every
benchmark, the scorecard and the regression references take the description from here.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def worker_count(n_jobs: int | None) -> int:
    """Local worker processes for ``n_jobs``: itself if positive, else :func:`cores`."""
    return n_jobs if n_jobs and n_jobs > 0 else cores()


def machine_info() -> dict:
    """CPU model, cores (``nproc``, affinity), Python, numpy, numba and the platform."""
    import numba
    import numpy as np

    return {
        "cpu_model": cpu_model(),
        "nproc": os.cpu_count(),
        "affinity": cores(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
    }


def machine_line() -> str:
    """One line for a report: ``<CPU model>, <n> cores``."""
    n = cores()
    return f"{cpu_model() or 'unknown CPU'}, {n} core{'s' if n != 1 else ''}"
