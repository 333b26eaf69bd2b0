"""The run's progress file: where the run is, for `utsim run`'s progress line and `utsim view`."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


class ProgressFile:
    """A small JSON file replaced whole (a reader never sees half of it); given up, with a warning, if it cannot be
    written. None: no file."""

    def __init__(self, path: str | None) -> None:
        self.path = Path(path) if path else None

    def write(self, progress: dict[str, Any]) -> None:
        if self.path is None:
            return
        try:
            part = self.path.with_name(self.path.name + ".part")
            part.write_text(json.dumps(progress))
            part.replace(self.path)
        except OSError as exc:
            log.warning("cannot write the progress file %s: %s", self.path, exc.strerror or exc)
            self.path = None
