"""Errors of the viewer."""

from __future__ import annotations

from utsim.errors import UtsimError


class ViewerError(UtsimError):
    """The view cannot start or serve (port taken, no run found, ...)."""
