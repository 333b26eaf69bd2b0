"""The agent host's configuration (what `utsim agents` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.mavlink.config import MavlinkConfig


@dataclass(frozen=True)
class AgentHostConfig:
    """Who the host is in the run and how patient it is."""

    run_id: str
    name: str = "agents"
    share_index: int = 0
    share_count: int = 0
    """Fly share `share_index` of `share_count` of the fleet; 0: all UAVs not yet taken."""
    join_timeout_s: float = 30.0
    wait_timeout_s: float = 10.0
    """How long to wait for a lockstep input (a medium's deliveries) before going on without it, when the
    world does not say (its answer timeout)."""
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    """Which UAVs are MAVLink vehicles, and where they send (default: none)."""
    mavlink_ports_file: str | None = None
    """Write the MAVLink endpoints (JSON) here once they are open (`utsim run` reads it)."""
    stats_path: str | None = None
    """Where to write the per-stage timing of the tick loop (JSON) at the end."""
    avoid: str | None = None
    """A sense-and-avoid algorithm (registered name) instead of the scenario's <avoidance>."""
