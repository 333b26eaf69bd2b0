"""One progress line on a terminal, rewritten in place; nothing when the output is not a terminal."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

T = TypeVar("T")


class ProgressLine:
    """`show` rewrites the line at most every `every_s` seconds; `end` leaves it and moves on."""

    def __init__(self, prefix: str, stream: TextIO | None = None, every_s: float = 1.0) -> None:
        self.prefix = prefix
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s
        self._next = 0.0
        self._shown = False

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (now < self._next and not force):
            return
        self._next = now + self.every_s
        self.stream.write(f"\r{self.prefix}{text}\x1b[K")
        self.stream.flush()
        self._shown = True

    def end(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


def duration(seconds: float) -> str:
    """'42 s', '3 min 5 s', '1 h 02 min'."""
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60)} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


def reading(items: Iterable[T], path: str | os.PathLike[str], what: str = "reading") -> Iterator[T]:
    """`items` (records of the recording at `path`, in log-time order), with a progress line on a terminal:
    how far into the recording's sim time they are."""
    from utsim.recording import end_time_ns

    line = ProgressLine(f"{what} {os.fspath(path)}: ")
    if not line.enabled:
        yield from items
        return
    end_ns = end_time_ns(path) or 0
    try:
        for item in items:
            log_ns = getattr(item, "log_time_ns", 0)
            line.show(f"t={log_ns / 1e9:.0f} s of {end_ns / 1e9:.0f} s" if end_ns else f"t={log_ns / 1e9:.0f} s")
            yield item
    finally:
        line.end()
