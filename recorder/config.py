"""The recorder's configuration (what `utsim recorder` reads from its command line)."""

from __future__ import annotations

from dataclasses import dataclass

from recorder.mcap_file import ZSTD_LEVEL
from utsim.clock import RECORDER_STEP_EVERY_TICKS


@dataclass(frozen=True)
class RecorderConfig:
    run_id: str
    out_path: str
    """The .mcap file to write (parent folders are made)."""
    name: str = "recorder"
    join_timeout_s: float = 30.0
    """How long to keep asking the world to admit us, seconds."""
    end_timeout_s: float = 10.0
    """After RunEnd, how long to wait for the final answers it lists, seconds."""
    command_line: tuple[str, ...] = ()
    """The command that started the run, for the metadata (default: this process's argv)."""
    visual: bool = True
    """Write the Foxglove visual layer (:mod:`utsim.foxglove`)."""
    max_backlog: int = 1_000_000
    """Samples waiting for the writer beyond which new samples are dropped (and counted)."""
    stats_path: str | None = None
    """Where to write the per-stage timing (JSON) at the end."""
    zstd_level: int = ZSTD_LEVEL
    """Chunk compression level (1-22): higher is smaller and slower."""
    announce_every: int = RECORDER_STEP_EVERY_TICKS
    """Lockstep: ticks between RecorderSteps (the first frame and the last are always announced; real time: each)."""
