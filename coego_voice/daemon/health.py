"""Health: loop timings, resident memory, and the 1 Hz message `coego status` prints.

Example:
    >>> timer = LoopTimer()
    >>> for ms in (1.0, 2.0, 3.0, 40.0):
    ...     timer.add(ms / 1e3)
    >>> timer.summary()["max_ms"]
    40.0
"""

from __future__ import annotations

import json
import os
import resource
from collections import deque
from pathlib import Path

import numpy as np


class LoopTimer:
    """The last `n` loop durations, summarized as p50 / p99 / max in ms."""

    def __init__(self, n: int = 500):
        self._ms: deque[float] = deque(maxlen=n)

    def add(self, seconds: float) -> None:
        self._ms.append(seconds * 1e3)

    def summary(self) -> dict[str, float]:
        if not self._ms:
            return {}
        a = np.fromiter(self._ms, float)
        return {"p50_ms": round(float(np.percentile(a, 50)), 3),
                "p99_ms": round(float(np.percentile(a, 99)), 3),
                "max_ms": round(float(a.max()), 3)}


def rss_mb() -> float:
    """Resident memory now (Linux /proc), else the peak from getrusage."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return round(pages * os.sysconf("SC_PAGE_SIZE") / 2**20, 1)
    except (OSError, ValueError, IndexError):
        return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def write_health_file(path: str, node: str, health: dict) -> None:
    """Atomically replace this node's entry in the health file (best effort)."""
    if not path:
        return
    target = Path(path.format(node=node))
    tmp = target.with_suffix(target.suffix + ".tmp")
    try:
        tmp.write_text(json.dumps(health, indent=1))
        tmp.replace(target)
    except OSError:
        pass  # a read-only /tmp must not stop the robot
