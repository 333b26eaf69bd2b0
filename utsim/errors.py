"""The one exception tree of UTSim: everything raised on purpose derives from UtsimError."""

from __future__ import annotations


class UtsimError(Exception):
    """Base of every error UTSim raises on purpose."""


class ScenarioError(UtsimError):
    """A scenario file that cannot be used; the message names file, line and what was expected."""

    def __init__(self, path: str, line: int | None, what: str) -> None:
        self.path = path
        self.line = line
        self.what = what
        where = f"{path}:{line}" if line else path
        super().__init__(f"{where}: {what}")


class WireError(UtsimError):
    """Bytes on the wire that do not decode as the expected message."""


class JoinError(UtsimError):
    """A participant could not join a run."""


class RunError(UtsimError):
    """A run that could not be started or did not finish cleanly."""


class ListenerTaken(UtsimError):
    """A zenoh listen endpoint's port is held by another process: the service exits with EXIT_LISTENER_TAKEN.

    `utsim run` picks its services' ports itself; when one is taken between the pick and the
    service's bind, it starts the services again on other ports.
    """


EXIT_LISTENER_TAKEN = 75
"""The exit code of a service whose listen endpoint was taken (sysexits' EX_TEMPFAIL: try again)."""
