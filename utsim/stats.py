"""Per-stage timing of a service's tick loop, written as JSON when the service ends (for `utsim bench`)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


class StageTimer:
    """Wall time spent in named stages of the tick loop, and ticks counted."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.ticks = 0
        self._started = time.perf_counter()
        self.first_tick_wall: float | None = None

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start

    def tick(self) -> None:
        if self.first_tick_wall is None:
            self.first_tick_wall = time.perf_counter()
        self.ticks += 1

    def report(self) -> dict[str, object]:
        ticks = max(self.ticks, 1)
        ticking = time.perf_counter() - self.first_tick_wall if self.first_tick_wall is not None else 0.0
        return {"ticks": self.ticks, "ticking_wall_s": round(ticking, 3),
                "ms_per_tick": {k: round(v * 1000 / ticks, 4) for k, v in sorted(self.seconds.items())}}

    def write(self, path: str | os.PathLike[str] | None) -> None:
        if path:
            Path(path).write_text(json.dumps(self.report(), indent=2) + "\n")
