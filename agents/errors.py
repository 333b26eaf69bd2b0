"""Errors of the agents service."""

from __future__ import annotations

from utsim.errors import UtsimError


class AgentError(UtsimError):
    """An agent host that cannot fly what it was given (unknown UAV id, bad plan)."""
