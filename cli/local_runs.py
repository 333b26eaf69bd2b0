"""The runs `utsim run` has going on this machine, so `utsim view` finds one without --connect.

Each run writes ``<run id>.json`` (run id, its world's endpoint, the pid of its `utsim run`)
into a folder of the user's own, ``$XDG_RUNTIME_DIR/utsim/runs`` (else
``/tmp/utsim-<uid>/runs``), and removes it when it ends; an entry whose process is gone is
ignored and removed.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class LocalRun:
    run_id: str
    world_endpoint: str
    pid: int


def folder() -> Path:
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    base = Path(runtime) / "utsim" if runtime else Path(tempfile.gettempdir()) / f"utsim-{os.getuid()}"
    return base / "runs"


def announce(run_id: str, world_endpoint: str) -> Path | None:
    """Write this run's entry; None when the folder cannot be written (the run goes on without one)."""
    path = folder() / f"{run_id}.json"
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        part = path.with_name(path.name + ".part")
        part.write_text(json.dumps({"run_id": run_id, "world_endpoint": world_endpoint, "pid": os.getpid()}))
        part.replace(path)
    except OSError:
        return None
    return path


def withdraw(path: Path | None) -> None:
    if path is not None:
        path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def running() -> list[LocalRun]:
    """The runs going on now, by run id."""
    out = []
    for path in sorted(folder().glob("*.json")):
        try:
            entry = json.loads(path.read_text())
            run = LocalRun(str(entry["run_id"]), str(entry["world_endpoint"]), int(entry["pid"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if _alive(run.pid):
            out.append(run)
        else:
            path.unlink(missing_ok=True)  # its `utsim run` died without removing it
    return out
