"""Signal handling, written once: a handler for some signals within a block, the previous ones restored after.

Services take SIGTERM like Ctrl-C (:func:`sigterm_as_interrupt`), so every service finishes what it
writes either way; a loop that must end between two steps takes both as an event (:class:`Caught`).
Handlers are installed from the main thread only; elsewhere (a service embedded in a test's thread)
the block runs without them.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

Handler = Callable[[int, FrameType | None], None] | signal.Handlers
"""A function of (signal number, frame), or signal.SIG_IGN / SIG_DFL."""
STOPPING = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def handled(handler: Handler, signals: tuple[signal.Signals, ...] = STOPPING) -> Iterator[None]:
    """Within the block, `signals` call `handler` (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, before in previous.items():
            signal.signal(sig, before)


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def sigterm_as_interrupt() -> contextlib.AbstractContextManager[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt, as Ctrl-C does."""
    return handled(_interrupt, (signal.SIGTERM,))


class Caught:
    """SIGINT and SIGTERM set `stop` (and `signal` to which came) instead of raising, within `handling()`."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.signal: int | None = None

    def _on(self, signum: int, frame: FrameType | None) -> None:
        self.signal = signum
        self.stop.set()

    def handling(self) -> contextlib.AbstractContextManager[None]:
        return handled(self._on)
