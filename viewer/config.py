"""The live view's configuration (what `utsim view` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ViewerConfig:
    run_id: str | None = None
    """The run to watch (default: the one run found on the network)."""
    host: str = "127.0.0.1"
    port: int = 8080
    """Web page port (0: any free port, logged)."""
    foxglove_port: int | None = None
    """Also serve Foxglove's WebSocket protocol on this port (None: no)."""
    max_rate_hz: float = 15.0
    """Frames per wall second to the page at most, whatever the tick rate."""
    scenario_path: str | None = None
    """Read the scene from this file instead of asking the run for it."""
    join_timeout_s: float = 60.0
    """How long to look for the run and its scenario, seconds."""
    exit_on_end: bool = False
    """Stop when the run ends (as `utsim run --view` does)."""
    name: str | None = None
    """Name in the join request (default: viewer-<random>)."""
