"""The medium's configuration (what `utsim medium` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MediumConfig:
    run_id: str
    name: str = "medium"
    join_timeout_s: float = 30.0
    """How long to keep asking the world to admit us, seconds."""
    wait_timeout_s: float = 10.0
    """Lockstep: how long to wait on frame k for the AgentSteps k-1 it lists, seconds, when the world does
    not say (its answer timeout)."""
    stats_path: str | None = None
    """Where to write the per-stage timing (JSON) at the end."""
