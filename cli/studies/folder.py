"""A study's output folder: which study it holds, its tables (written atomically), its cases' folders.

    DIR/study.toml          the study file (for a study made in code, one that reads back as it)
    DIR/study.json          the study's identity, its case ids, metrics and code version
    DIR/results.csv         one row per finished case, in plan order
    DIR/summary.csv         the rows grouped over their seeds (cli.studies.aggregate)
    DIR/cases/<id>/         scenario.xml, case.json, run.log and the run's own outputs
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from utsim.errors import UtsimError

OUTPUTS = ("study.toml", "study.json", "results.csv", "summary.csv", "cases")


def write_atomically(path: Path, text: str) -> None:
    """`text` into `path` through a temporary file beside it: a reader sees the old file or the new, never half."""
    with tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=f".{path.name}.", suffix=".part", delete=False,
                                     newline="") as stream:
        try:
            stream.write(text)
        except BaseException:
            stream.close()
            os.unlink(stream.name)
            raise
    try:
        os.replace(stream.name, path)
    except BaseException:
        Path(stream.name).unlink(missing_ok=True)
        raise


def csv_text(columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as CSV (None and missing cells empty)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows([{k: ("" if v is None else v) for k, v in row.items()} for row in rows])
    return out.getvalue()


class StudyFolder:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.cases = path / "cases"
        self.results = path / "results.csv"
        self.summary = path / "summary.csv"
        self.identity_file = path / "study.json"

    def case(self, case_id: str) -> Path:
        return self.cases / case_id

    def held_identity(self) -> str | None:
        """The identity of the study the folder holds (None: none; '?': a study.json that does not read)."""
        if not self.identity_file.exists():
            return None
        try:
            return str(json.loads(self.identity_file.read_text())["identity"])
        except (OSError, ValueError, KeyError, TypeError):
            return "?"

    def take(self, identity: str, name: str, force: bool) -> None:
        """Make the folder this study's: one holding another study is refused unless `force`, which (always)
        clears the study outputs first."""
        for place in (self.path, *self.path.parents):
            if place.exists() and not place.is_dir():
                raise UtsimError(f"--out {self.path}: {place} is a file; a study is written into a folder")
        held = self.held_identity()
        if held not in (None, identity) and not force:
            raise UtsimError(f"--out {self.path} holds another study ({held}); this one ({name}) is {identity} "
                             "(its cases or the code differ): give another --out, or --force to replace it")
        if force:
            self.clear()
        try:
            self.cases.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UtsimError(f"--out {self.path}: cannot make it ({exc.strerror})") from None

    def clear(self) -> None:
        for name in OUTPUTS:
            path = self.path / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists() or path.is_symlink():
                path.unlink()

    def rows(self) -> dict[str, dict[str, str]]:
        """results.csv's rows by case id, as written (empty when there is none)."""
        try:
            with open(self.results, newline="") as stream:
                return {row["case_id"]: row for row in csv.DictReader(stream) if row.get("case_id")}
        except FileNotFoundError:
            return {}
        except (OSError, csv.Error, KeyError) as exc:
            raise UtsimError(f"{self.results}: cannot read it ({exc}); --force starts the study again") from None

    def write_json(self, path: Path, value: object) -> None:
        write_atomically(path, json.dumps(value, indent=2) + "\n")
