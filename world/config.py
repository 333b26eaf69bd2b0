"""The world service's configuration (what `utsim world` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass

from utsim.clock import RECORDER_LAG_TICKS
from utsim.zconfig import LEASE_S


@dataclass(frozen=True)
class WorldConfig:
    scenario_path: str
    run_id: str
    seed: int | None = None
    """Overrides the scenario's seed."""
    until_s: float | None = None
    control_period_s: float | None = None
    """Overrides the scenario's control period (a whole number of physics steps)."""
    realtime: bool = False
    speed: float = 1.0
    """Real-time pacing factor: sim seconds per wall second."""
    pace: float | None = None
    """A lockstep run no faster than this many sim seconds per wall second (None: as fast as the answers
    come). Pacing never changes what a lockstep run records; real time (`realtime`) has its own `speed`."""
    expect: tuple[tuple[str, int], ...] = ()
    """(role, count) that must have joined before the first tick."""
    start_timeout_s: float = 60.0
    answer_timeout_s: float = 5.0
    recorder_lag_ticks: int = RECORDER_LAG_TICKS
    end_timeout_s: float = 15.0
    stats_path: str | None = None
    """Where to write the per-stage timing of the tick loop (JSON) at the end."""
    progress_path: str | None = None
    """Where to keep the run's progress (JSON: tick, sim_time_s, wall_s, uavs, done), rewritten every second."""
    link_lease_s: float = LEASE_S
    """The zenoh link lease (`--lease`): a participant's token that goes after half of it in silence is
    a cut link, not a participant that left (utsim.participant.fell_silent)."""

    @property
    def paced_speed(self) -> float | None:
        """Sim seconds per wall second the ticks are held to (real time's speed, or a lockstep run's pace)."""
        return self.speed if self.realtime else self.pace
