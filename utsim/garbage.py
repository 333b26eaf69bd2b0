"""Counting and rate-limited logging of samples that are refused: not sealed for the run, or not decodable.

A zenoh callback never raises on garbage: it hands the key and the WireError to a
:class:`DropCounter` and returns.
"""

from __future__ import annotations

import logging
import threading
import time

DEFAULT_LOG_INTERVAL_S = 10.0


class DropCounter:
    """Thread-safe count of dropped samples per key; logs at most once per key per interval."""

    def __init__(self, log: logging.Logger, interval_s: float = DEFAULT_LOG_INTERVAL_S) -> None:
        self._log = log
        self._interval_s = interval_s
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._unlogged: dict[str, int] = {}
        self._last_log: dict[str, float] = {}

    def drop(self, key: str, reason: Exception | str) -> None:
        now = time.monotonic()
        with self._lock:
            self._counts[key] = self._counts.get(key, 0) + 1
            self._unlogged[key] = self._unlogged.get(key, 0) + 1
            last = self._last_log.get(key)
            if last is not None and now - last < self._interval_s:
                return
            self._last_log[key] = now
            n = self._unlogged.pop(key)
        self._log.warning("dropped %d sample(s) on %s: %s", n, key, reason)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)
