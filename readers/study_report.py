"""`utsim report DIR` of a study folder: its summary.csv drawn, every point a mean with its 95 % interval.

summary.csv (written by `utsim study run`, docs/studies.md) has one row per combination of
the non-seed factors and metric: the factors' values, ``metric``, ``n`` (seeds that gave a
value), ``mean``, ``sd`` and the Student's t interval ``ci95_low``..``ci95_high`` (empty
with one seed). Each figure puts one factor on the x axis (``uavs`` when the study has it,
else the first factor whose values are all numbers, else the first factor as categories)
and draws one line per combination of the others (one per algorithm in the paper's third
scenario), with the interval as bars. The seeds behind each point are in the legend when
they are the same for all, else in table.csv, which lists every point.

The figures: collided (Figure 12), percent_collided (Figure 13), the messages (Figure 14:
periodic, received and total), flight-time overhead, and the safety metrics (losses of
separation, their time and severity, NMACs, conflicts, least separation), each when the
study has it. A study of the paper's third scenario as published also marks the points
the paper's text states.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from utsim.errors import UtsimError

Series = dict[str, Any]
STATS = ("metric", "n", "mean", "sd", "ci95_low", "ci95_high")
FIGURES: tuple[tuple[str, tuple[str, ...], str, str], ...] = (
    ("collided.png", ("collided",), "collided UAVs", "Collided vs starting UAVs (Figure 12)"),
    ("percent_collided.png", ("percent_collided",), "collided (%)", "Percentage of UAVs collided (Figure 13)"),
    ("messages.png", ("periodic_messages", "received_messages", "total_messages"), "messages",
     "Periodic update, received and total messages (Figure 14)"),
    ("flight_time_overhead.png", ("flight_time_overhead",), "flight time / straight-line time",
     "Flight-time overhead"),
    ("los.png", ("los",), "losses of separation", "Losses of separation (pairs' intervals)"),
    ("los_time.png", ("los_time_s",), "summed duration (s)", "Time spent in losses of separation"),
    ("los_severity.png", ("los_severity_mean", "los_severity_max"), "severity (1 - d_min / R)",
     "Intrusion severity of the losses of separation"),
    ("nmac.png", ("nmac",), "near mid-air collisions", "Near mid-air collisions"),
    ("conflicts.png", ("conflicts",), "conflicts", "Conflicts (state-based, over the look-ahead)"),
    ("min_separation.png", ("min_separation_m", "min_separation_mean_m"), "metres", "Least separation"),
)
"""(file, metrics, y label, title) of each figure, drawn when the study has any of its metrics."""
PAPER3_STATED = {"collided": {200: 100.0, 750: 585.0}, "percent_collided": {200: 50.0, 750: 78.0}}
"""The third scenario's points the paper's text states: half of 200 UAVs, "slightly less than 600" of 750."""


class StudyReportError(UtsimError):
    """A study folder whose tables cannot be drawn."""


@dataclass(frozen=True)
class Point:
    x: float
    label: str
    """The x value as the factor gave it (for categories)."""
    n: int
    mean: float
    low: float | None
    high: float | None


def is_study(path: Path) -> bool:
    return path.is_dir() and (path / "summary.csv").is_file() and (path / "results.csv").is_file()


def read_summary(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The factor columns and the rows of a study's summary.csv (StudyReportError naming what is wrong)."""
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        fields = list(reader.fieldnames or [])
        missing = [c for c in STATS if c not in fields]
        if missing:
            raise StudyReportError(f"{path}: lacks column(s) {', '.join(missing)} (is it a study's summary.csv?)")
        return [f for f in fields if f not in STATS], list(reader)


def _number(text: str | None) -> float | None:
    try:
        return None if text is None or text == "" else float(text)
    except ValueError:
        return None


def x_factor(factors: Sequence[str], rows: Sequence[Mapping[str, str]]) -> tuple[str | None, bool]:
    """The factor on the x axis and whether it is numeric (None: the study has one combination)."""
    if not factors:
        return None, False
    if "uavs" in factors:
        return "uavs", True
    for f in factors:
        if all(_number(r[f]) is not None for r in rows):
            return f, True
    return factors[0], False


def lines(factors: Sequence[str], rows: Sequence[Mapping[str, str]],
          metric: str) -> dict[str, list[Point]]:
    """One line of points per combination of the factors other than the x one, for `metric`."""
    x, numeric = x_factor(factors, rows)
    others = [f for f in factors if f != x]
    categories: dict[str, int] = {}
    out: dict[str, list[Point]] = {}
    for row in rows:
        if row["metric"] != metric:
            continue
        mean = _number(row["mean"])
        if mean is None:
            continue
        label = row[x] if x is not None else ""
        position = (_number(label) if numeric else categories.setdefault(label, len(categories))) or 0.0
        name = ", ".join(f"{f}={row[f]}" for f in others) if len(others) > 1 else (row[others[0]] if others else "")
        out.setdefault(name or metric, []).append(Point(float(position), label, int(float(row["n"])), mean,
                                                        _number(row["ci95_low"]), _number(row["ci95_high"])))
    return {name: sorted(points, key=lambda p: p.x) for name, points in out.items()}


def _draw(factors: Sequence[str], rows: Sequence[Mapping[str, str]], metrics: Sequence[str], ylabel: str,
          title: str, path: Path, stated: Mapping[str, Mapping[int, float]]) -> Series:
    x, numeric = x_factor(factors, rows)
    fig = Figure(figsize=(7.5, 4.8))
    ax = fig.subplots()
    drawn: Series = {}
    seeds: set[int] = set()
    for metric in metrics:
        for name, points in lines(factors, rows, metric).items():
            xs = np.array([p.x for p in points])
            mean = np.array([p.mean for p in points])
            low = np.array([p.mean - p.low if p.low is not None else 0.0 for p in points])
            high = np.array([p.high - p.mean if p.high is not None else 0.0 for p in points])
            label = name if len(metrics) == 1 else (metric if name == metric else f"{metric} ({name})")
            ax.errorbar(xs, mean, yerr=np.vstack([low, high]), marker="o", capsize=3, label=label)
            drawn[label] = {"x": xs.tolist(), "mean": mean.tolist(), "ci95_low": [p.low for p in points],
                            "ci95_high": [p.high for p in points], "n": [p.n for p in points]}
            seeds.update(p.n for p in points)
            if not numeric:
                ax.set_xticks(xs, [p.label for p in points])
        for n, value in stated.get(metric, {}).items():
            ax.plot([n], [value], linestyle="none", marker="X", markersize=11, color="tab:red",
                    label="paper (stated in its text)" if "paper" not in drawn else None)
            drawn["paper"] = {"x": list(stated[metric]), "mean": list(stated[metric].values())}
    ax.set_xlabel("starting UAVs" if x == "uavs" else (x or ""))
    ax.set_ylabel(ylabel)
    each = (f"{next(iter(seeds))} seeds a point" if len(seeds) == 1 else "seeds per point in table.csv")
    ax.set_title(f"{title}\nmean and 95 % t interval, {each}", fontsize=10)
    if all(v >= 0 for d in drawn.values() for v in d["mean"]):
        ax.set_ylim(bottom=0)
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return drawn


def is_paper3_study(folder: Path) -> bool:
    """A study of the paper's third scenario as published (the paper3 generator in its 1 km square)."""
    try:
        scenario = json.loads((folder / "study.json").read_text()).get("scenario", {})
    except (OSError, ValueError):
        return False
    arguments = scenario.get("arguments", {}) if isinstance(scenario, dict) else {}
    return scenario.get("generator") == "paper3" and float(arguments.get("area_m") or 0) == 1000.0


def study_report(folder: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> tuple[dict[str, Series],
                                                                                           list[dict[str, Any]]]:
    """Every figure a study's summary.csv has the metrics of, and the table of every point."""
    study = Path(folder)
    factors, rows = read_summary(study / "summary.csv")
    if not rows:
        raise StudyReportError(f"{study / 'summary.csv'}: no finished case to draw yet")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    have = {r["metric"] for r in rows}
    stated = PAPER3_STATED if is_paper3_study(study) else {}
    figures = {}
    for file, metrics, ylabel, title in FIGURES:
        drawable = [m for m in metrics if m in have and lines(factors, rows, m)]
        if drawable:
            figures[file] = _draw(factors, rows, drawable, ylabel, title, out / file, stated)
    table = [{**{f: r[f] for f in factors}, "metric": r["metric"], "n": r["n"], "mean": r["mean"],
              "ci95": "" if _number(r["ci95_low"]) is None else f"{r['ci95_low']} .. {r['ci95_high']}"}
             for r in rows]
    with open(out / "table.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    return figures, table
