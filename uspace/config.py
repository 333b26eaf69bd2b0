"""The U-space service's configuration (what `utsim uspace` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class UspaceConfig:
    run_id: str
    name: str = "uspace"
    join_timeout_s: float = 30.0
    """How long to keep asking the world to admit us, seconds."""
    wait_timeout_s: float = 10.0
    """Lockstep: how long to wait on frame k for the AgentSteps k-1 it lists, when the world does not say."""
    stats_path: str | None = None
    """Where to write the per-stage timing (JSON) at the end."""
