"""`utsim report RUN_DIR_OR_SWEEP_CSV --out DIR`: the paper's figures as PNGs and an index.html.

For a run directory (``run.mcap`` and ``summary.json`` as `utsim run` leaves them) the
logs are derived from the recording (:mod:`readers.logs`, written to ``DIR/logs``) and
plotted:

* ``timeline_<uav>.png``: every event and message of one UAV over time (paper Figure 8);
* ``periodic.png``: periodic messages transmitted per period, over time (Figure 10;
  the period is the scenario's ``periodic_period_s``);
* ``active.png``: active UAVs over time, with those airborne and on the ground (the active-UAVs log);
* ``trajectories.png``: top-down x/y tracks of the UAVs over the buildings' footprints, collisions as red
  crosses and losses of separation as dashed lines between the pair where they began.

A sweep CSV (one row per run of one scenario at different fleet sizes) has at least the columns

``uavs``               UAVs at the start of the run
``collided``           UAVs that collided during the run
``percent_collided``   100 * collided / uavs
``periodic_messages``  periodic (update) messages transmitted
``total_messages``     every message in the UAVs' logs: transmitted (``sent_messages``) plus
                       received (``received_messages``, one per receiver reached)

(:func:`sweep_row` makes one from a summary.json); `utsim sweep` adds ``avoid`` (the
sense-and-avoid algorithm), ``seed``, ``flight_time_overhead`` and the scenario's ``preset``.
It gives, one line per algorithm (means over the seeds, bars from least to greatest):
``collided.png`` (Figure 12), ``percent_collided.png`` (Figure 13), ``messages.png``
(Figure 14: periodic and total messages) and ``flight_time_overhead.png``; on a sweep of the
paper's third scenario as published (preset paper3, 1 km square) the paper's two stated points
are marked on Figures 12 and 13. ``table.csv`` (also on index.html) holds the figures' data.

Every plotting function returns the data series it drew, so tests compare them with the logs.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
from array import array
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch, Polygon

from readers.logs import COLUMNS, LogFiles, Row, derive, scenario_of
from readers.study_report import is_study, study_report
from readers.summary import sweep_row  # noqa: F401  (a sweep CSV's row, from a summary)
from utsim.errors import UtsimError
from utsim.recording import decoded
from utsim.scenario import Scenario

SWEEP_COLUMNS = ("uavs", "collided", "percent_collided", "periodic_messages", "total_messages")
MAX_TIMELINES = 20
"""A run's report draws the timelines of its first MAX_TIMELINES UAVs (index.html says when there are more)."""
MAX_LEGEND = 12
"""The trajectories' legend names at most this many UAVs."""
ZONE_COLOURS = {"no-fly": "red", "restricted": "darkorange", "keep-in": "green"}
"""How the trajectories draw each kind of zone of the airspace (a keep-in zone as its dashed outline)."""
MAX_LOSS_MARKS = 500
"""The trajectories mark at most this many losses of separation (the first ones), so a dense run stays readable."""
LABEL_GAP = 0.04
"""A timeline row labels its events at most once per this share of the time axis."""
DPI = 110

Series = dict[str, Any]


class ReportError(UtsimError):
    """Input a report cannot be made from."""


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "uav"


# --- one run ---------------------------------------------------------------------------

EVENT_ORDER = ("sent", "received", "detected", "out_of_range", "took_off", "landed", "powered_on", "powered_off",
               "plan_done", "emergency", "collided", "conflict_start", "conflict_end", "los_start", "los_end",
               "nmac_start", "nmac_end", "min_separation")
EVENT_COLOURS = {"sent": "tab:blue", "received": "tab:green", "detected": "tab:purple", "out_of_range": "tab:gray",
                 "collided": "tab:red", "emergency": "gold", "landed": "tab:brown", "took_off": "tab:cyan",
                 "plan_done": "black", "powered_on": "tab:olive", "powered_off": "tab:pink",
                 "conflict_start": "goldenrod", "conflict_end": "goldenrod", "los_start": "darkorange",
                 "los_end": "darkorange", "nmac_start": "darkred", "nmac_end": "darkred", "min_separation": "black"}


def plot_timeline(uav: str, rows: Sequence[Sequence[Any]], path: Path) -> Series:
    """Figure 8: one row of markers per kind of event of one UAV. Returns {event: [time_s, ...]}."""
    series: Series = {}
    for time_s, event, *_ in rows:
        series.setdefault(event, []).append(float(time_s))
    kinds = [k for k in EVENT_ORDER if k in series] + sorted(set(series) - set(EVENT_ORDER))
    fig = Figure(figsize=(10, 1.2 + 0.45 * max(len(kinds), 1)))
    ax = fig.subplots()
    for y, kind in enumerate(kinds):
        ax.scatter(series[kind], [y] * len(series[kind]), s=36, marker="|" if kind in ("sent", "received") else "o",
                   color=EVENT_COLOURS.get(kind, "tab:orange"), linewidths=2, zorder=3)
    labels: dict[tuple[float, str], list[str]] = {}
    for time_s, event, other, *_ in rows:
        if event in ("detected", "out_of_range", "collided", "received", "los_start", "nmac_start") and other:
            names = labels.setdefault((float(time_s), event), [])
            if str(other) not in names:
                names.append(str(other))
    span = max((float(r[0]) for r in rows), default=0.0) or 1.0
    shown_until: dict[str, float] = {}
    for (time_s, event), names in sorted(labels.items()):
        # a label per LABEL_GAP of the time axis and row at most: on a busy UAV the rest would be one smear
        if time_s < shown_until.get(event, -math.inf):
            continue
        shown_until[event] = time_s + LABEL_GAP * span
        text = ", ".join(names[:3]) + (f" +{len(names) - 3}" if len(names) > 3 else "")
        ax.annotate(text, (time_s, kinds.index(event)), xytext=(2, 5), textcoords="offset points",
                    fontsize=7, rotation=30)
    ax.set_yticks(range(len(kinds)), kinds)
    ax.set_ylim(-0.7, len(kinds) - 0.3)
    ax.set_xlabel("sim time (s)")
    ax.set_title(f"Message and event log of {uav}")
    ax.grid(axis="x", alpha=0.3)
    _save(fig, path)
    return series


def plot_periodic(messages: Sequence[Sequence[Any]] | np.ndarray, period_s: float, path: Path) -> Series:
    """Figure 10: periodic messages transmitted in each period [k*p, (k+1)*p). Returns {"start_s", "count"}.

    `messages`: the messages log's rows, or (an array) the times of its periodic messages alone."""
    times = messages if isinstance(messages, np.ndarray) else \
        np.array([float(r[0]) for r in messages if r[2] == "periodic"])
    last = float(times.max()) if times.size else 0.0
    bins = np.arange(0.0, (math.floor(last / period_s) + 2) * period_s, period_s)
    counts, _ = np.histogram(times, bins=bins)
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    ax.plot(bins[:-1], counts, marker="o", drawstyle="steps-post")
    ax.set_xlabel("sim time (s)")
    ax.set_ylim(bottom=0)
    ax.set_ylabel(f"periodic messages per {period_s:g} s")
    ax.set_title("Periodic update messages")
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {"start_s": bins[:-1].tolist(), "count": counts.tolist()}


def plot_active(active: Sequence[Sequence[Any]], path: Path) -> Series:
    """The active-UAVs log: active (the paper's: not collided, not lost), airborne and on the ground, over time."""
    t = [float(r[0]) for r in active]
    columns = COLUMNS["active_uavs"][1:]
    drawn: Series = {"time_s": t}
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    for name in ("active", "airborne", "on_ground"):
        drawn[name] = [int(r[1 + columns.index(name)]) for r in active]
        ax.plot(t, drawn[name], drawstyle="steps-post", label=name.replace("_", " "))
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("UAVs")
    ax.set_title("Active UAVs (neither collided nor lost), airborne and on the ground")
    ax.set_ylim(bottom=0)
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)
    return drawn


def plot_trajectories(tracks: Mapping[str, np.ndarray], scenario: Scenario | None, path: Path,
                      collisions: Sequence[np.ndarray] = (), losses: Sequence[np.ndarray] = ()) -> Series:
    """Top-down map: each UAV's (K, 2) x/y track, the footprints of the passive objects, each collision ((2,) x/y,
    a red cross) and each loss of separation where it began ((2, 2): the two UAVs then, joined by a dashed line)."""
    from utsim.foxglove import yaw_corners

    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    objects = scenario.objects if scenario else ()
    for obj in objects:
        ring = yaw_corners(obj.position, obj.half_extents, obj.orientation)
        ax.add_patch(Polygon(ring, closed=True, facecolor="0.75", edgecolor="0.35"))
        ax.annotate(obj.name, obj.position[:2], ha="center", va="center", fontsize=7)
    for zone in scenario.airspace.zones if scenario else ():
        colour = ZONE_COLOURS.get(zone.kind, "grey")
        shape: Patch = (Circle(zone.centre, zone.radius_m) if zone.centre is not None
                        else Polygon(zone.polygon, closed=True))
        shape.set(facecolor=colour, alpha=0.15 if zone.kind != "keep-in" else 0.0, edgecolor=colour, linewidth=1.5,
                  linestyle="-" if zone.kind != "keep-in" else "--")
        ax.add_patch(shape)
        cx, cy = zone.centre if zone.centre is not None else np.mean(np.asarray(zone.polygon), axis=0)
        ax.annotate(f"{zone.name} ({zone.kind})", (float(cx), float(cy)), ha="center", va="center", fontsize=7,
                    color=colour)
    for corridor in scenario.airspace.corridors if scenario else ():
        xy = np.asarray(corridor.points)
        ax.plot(xy[:, 0], xy[:, 1], color="0.5", linewidth=2, alpha=0.5, solid_capstyle="butt")
    for station in scenario.stations if scenario else ():
        ax.plot(*station.position[:2], marker="s", color="tab:green")
        ax.annotate(station.name, station.position[:2], xytext=(4, 4), textcoords="offset points", fontsize=7)
    for name, track in tracks.items():
        if not len(track):
            continue
        (line,) = ax.plot(track[:, 0], track[:, 1], label=name)
        ax.plot(track[0, 0], track[0, 1], "o", color=line.get_color())
        ax.plot(track[-1, 0], track[-1, 1], "x", color=line.get_color())
    for i, pair in enumerate(losses):
        ax.plot(pair[:, 0], pair[:, 1], "--", color="black", linewidth=1.2,
                label="loss of separation" if i == 0 else None)
    if len(collisions):
        at = np.array(collisions)
        ax.plot(at[:, 0], at[:, 1], "X", color="red", markeredgecolor="black", markersize=10, label="collision")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("Trajectories (o start, x end)" if len(tracks) <= MAX_LEGEND
                 else f"Trajectories of {len(tracks)} UAVs (o start, x end)")
    if 0 < len(tracks) <= MAX_LEGEND or len(collisions) or len(losses):  # more names would run off the figure
        handles, labels = ax.get_legend_handles_labels()
        kept = [(h, lab) for h, lab in zip(handles, labels)
                if len(tracks) <= MAX_LEGEND or lab in ("collision", "loss of separation")]
        ax.legend(*zip(*kept), fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {name: track.copy() for name, track in tracks.items()}


def tracks(mcap_path: str | os.PathLike[str], names: Mapping[int, str], max_uavs: int = 200) -> dict[str, np.ndarray]:
    """(K, 3) sim time (s), x and y of each UAV from its StateFrames, one point every 0.2 s of sim time."""
    points: dict[int, list[np.ndarray]] = {}
    next_ns = 0
    for log_ns, frame in decoded(mcap_path, "StateFrame"):
        if log_ns < next_ns:
            continue
        next_ns = log_ns + 200_000_000
        for row, uav_id in enumerate(frame.ids[:max_uavs].tolist()):
            points.setdefault(uav_id, []).append(np.array([log_ns / 1e9, *frame.position[row, :2]], np.float64))
    return {names.get(i, f"uav{i}"): np.array(p) for i, p in sorted(points.items())}


def _where(track: np.ndarray | None, t_s: float) -> np.ndarray | None:
    """(2,) x/y of a (K, 3) track at its last point not after `t_s` (None: no track)."""
    if track is None or not len(track):
        return None
    return track[max(0, int(np.searchsorted(track[:, 0], t_s, side="right")) - 1), 1:]


def marks(tracks_s: Mapping[str, np.ndarray], collisions: Sequence[Row],
          losses: Sequence[Row]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Where the collisions (rows of the collisions log) and the losses of separation (rows of the los log)
    happened, on the tracks drawn: ((2,) x/y each, (2, 2) the pair's x/y each)."""
    hits = [p for t, uav, *_ in collisions if (p := _where(tracks_s.get(uav), float(t))) is not None]
    pairs = []
    for start_s, _, _, uav, other, *_ in losses:
        a, b = _where(tracks_s.get(uav), float(start_s)), _where(tracks_s.get(other), float(start_s))
        if a is not None and b is not None:
            pairs.append(np.array([a, b]))
    return hits, pairs


class _Drawn(LogFiles):
    """The logs written under a folder as they come, keeping only what the run's figures draw: the timelines
    of the first MAX_TIMELINES UAVs, the active-UAVs log and the times of the periodic messages (8 bytes each),
    so a report of ten thousand UAVs holds no more than `utsim logs` does."""

    def __init__(self, out_dir: Path) -> None:
        super().__init__(out_dir)
        self.timelines: dict[str, list[Row]] = {}
        self.active: list[Row] = []
        self.periodic = array("d")
        self.collisions: list[Row] = []
        self.losses: list[Row] = []

    def rows(self, table: str, rows: list[Row]) -> None:
        if table.startswith("uav/") and (table in self.timelines or len(self.timelines) < MAX_TIMELINES):
            self.timelines.setdefault(table, []).extend(rows)
        elif table == "active_uavs":
            self.active.extend(rows)
        elif table == "messages":
            self.periodic.extend(float(r[0]) for r in rows if r[2] == "periodic")
        elif table == "collisions":
            self.collisions.extend(rows)
        elif table == "los" and len(self.losses) < MAX_LOSS_MARKS:
            self.losses.extend(rows[:MAX_LOSS_MARKS - len(self.losses)])
        super().rows(table, rows)


def run_report(run_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    """Every figure of one run; returns {png file name: plotted series}."""
    run = Path(run_dir)
    mcap_path = run / "run.mcap" if run.is_dir() else run
    if not mcap_path.is_file():
        raise ReportError(f"{run}: no run.mcap (give a run directory, its run.mcap, or a sweep CSV)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    drawn = _Drawn(out / "logs")
    uav_names = derive(mcap_path, drawn).uav_names  # the logs written as they are derived, as `utsim logs` does
    scenario = scenario_of(mcap_path)
    period = scenario.periodic_period_s if scenario else 5.0
    figures: dict[str, Series] = {}
    uav_tables = [t for t in drawn.counts if t.startswith("uav/")]
    for table in uav_tables[:MAX_TIMELINES]:
        name = table.removeprefix("uav/")
        file = f"timeline_{_slug(name)}.png"
        figures[file] = plot_timeline(name, drawn.timelines[table], out / file)
    figures["periodic.png"] = plot_periodic(np.frombuffer(drawn.periodic, np.float64), period, out / "periodic.png")
    figures["active.png"] = plot_active(drawn.active, out / "active.png")
    timed = tracks(mcap_path, uav_names)
    hits, losses = marks(timed, drawn.collisions, drawn.losses)
    figures["trajectories.png"] = plot_trajectories({name: t[:, 1:] for name, t in timed.items()}, scenario,
                                                    out / "trajectories.png", hits, losses)
    summary_path = run / "summary.json" if run.is_dir() else run.parent / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if len(uav_tables) > MAX_TIMELINES:
        summary = {"timelines": f"the first {MAX_TIMELINES} of {len(uav_tables)} UAVs (every UAV's log is in logs/uav/)",
                   **summary}
    _index(out, f"UTSim run {summary.get('run_id', run.name)}", figures, summary)
    return figures


# --- a sweep ----------------------------------------------------------------------------

PAPER3_STATED = {"collided": {200: 100.0, 750: 585.0}, "percent_collided": {200: 50.0, 750: 78.0}}
"""The third scenario's points the paper's text states: half of 200 UAVs, "slightly less than 600" of 750."""
TABLE_COLUMNS = ("collided", "percent_collided", "periodic_messages", "sent_messages", "received_messages",
                 "total_messages", "flight_time_overhead")


def read_sweep(path: str | os.PathLike[str]) -> dict[str, dict[str, list[float]]]:
    """Per algorithm (the `avoid` column; "runs" without one): fleet sizes, runs of each, and every numeric
    column's mean, least and greatest over the seeds ("C", "C_min", "C_max"), by fleet size.

    ReportError naming what is missing or malformed.
    """
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        fields = reader.fieldnames or []
        missing = [c for c in SWEEP_COLUMNS if c not in fields]
        if missing:
            raise ReportError(f"{path}: sweep CSV lacks column(s) {', '.join(missing)} "
                              f"(expected at least {','.join(SWEEP_COLUMNS)})")
        numeric = [c for c in fields if c in SWEEP_COLUMNS or c in TABLE_COLUMNS]
        groups: dict[str, dict[float, list[dict[str, float]]]] = {}
        for line, row in enumerate(reader, start=2):
            try:
                values = {c: float(row[c]) for c in numeric if row.get(c) not in (None, "")}
                uavs = float(row["uavs"])
            except (TypeError, ValueError):
                raise ReportError(f"{path}:{line}: expected numbers in {','.join(numeric)}") from None
            if not all(c in values for c in SWEEP_COLUMNS):
                raise ReportError(f"{path}:{line}: expected numbers in {','.join(SWEEP_COLUMNS)}")
            groups.setdefault(row.get("avoid") or "runs", {}).setdefault(uavs, []).append(values)
    out: dict[str, dict[str, list[float]]] = {}
    for avoid, by_n in sorted(groups.items()):
        sizes = sorted(by_n)
        series: dict[str, list[float]] = {"uavs": sizes, "runs": [float(len(by_n[n])) for n in sizes]}
        for c in numeric:
            if c == "uavs":
                continue
            per_n = [[r[c] for r in by_n[n] if c in r] for n in sizes]
            series[c] = [float(np.mean(v)) if v else math.nan for v in per_n]
            series[f"{c}_min"] = [float(min(v)) if v else math.nan for v in per_n]
            series[f"{c}_max"] = [float(max(v)) if v else math.nan for v in per_n]
        out[avoid] = series
    return out


def is_paper3(path: str | os.PathLike[str]) -> bool:
    """A sweep of the paper's third scenario as published (preset paper3 in the 1 km square), every row."""
    with open(path, newline="") as stream:
        rows = list(csv.DictReader(stream))
    try:
        return bool(rows) and all(r.get("preset") == "paper3" and float(r.get("area_m") or 0) == 1000.0
                                  for r in rows)
    except ValueError:
        return False


def _by_algorithm(groups: Mapping[str, Mapping[str, list[float]]], column: str, ylabel: str, title: str,
                  path: Path, stated: Mapping[int, float] | None, from_zero: bool = True) -> Series:
    """One line per algorithm (means over seeds, bars from least to greatest), the paper's points marked."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    drawn: Series = {}
    for avoid, series in groups.items():
        y = np.asarray(series[column])
        low, high = y - np.asarray(series[f"{column}_min"]), np.asarray(series[f"{column}_max"]) - y
        ax.errorbar(series["uavs"], y, yerr=np.vstack([low, high]), marker="o", capsize=3, label=avoid)
        drawn[avoid] = {"uavs": list(series["uavs"]), column: [float(v) for v in y]}
    if stated:
        ax.plot(list(stated), list(stated.values()), linestyle="none", marker="X", markersize=11, color="tab:red",
                label="paper (stated in its text)")
        drawn["paper"] = {"uavs": [float(n) for n in stated], column: list(stated.values())}
    ax.set_xlabel("starting UAVs")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if from_zero:
        ax.set_ylim(bottom=0)  # counts and shares: never below zero, also when all are zero
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)
    return drawn


def _messages(groups: Mapping[str, Mapping[str, list[float]]], path: Path) -> Series:
    """Figure 14: periodic (update), received and total messages by fleet size, per algorithm; on linear
    axes as the paper draws it, and on logarithmic ones, beside lines growing as N and as N^2."""
    fig = Figure(figsize=(12, 4.5))
    linear, logs = fig.subplots(1, 2)
    drawn: Series = {}
    lines = (("periodic_messages", "periodic update messages", "o", "-"),
             ("received_messages", "received messages", "^", ":"),
             ("total_messages", "total messages (sent + received)", "s", "--"))
    for avoid, series in groups.items():
        label = "" if len(groups) == 1 else f" ({avoid})"
        drawn[avoid] = {"uavs": list(series["uavs"])}
        for column, name, marker, style in lines:
            if column not in series:
                continue
            for ax in (linear, logs):
                ax.plot(series["uavs"], series[column], marker=marker, linestyle=style, label=f"{name}{label}")
            drawn[avoid][column] = list(series[column])
    first = next(iter(groups.values()), None)
    if first is not None and first["uavs"] and first["periodic_messages"][0] > 0:
        n = np.asarray(first["uavs"], float)
        for power, name in ((1, "grows as N"), (2, "grows as N^2")):
            logs.plot(n, first["periodic_messages"][0] * (n / n[0]) ** power, color="grey", alpha=0.5,
                      linewidth=1, linestyle="-" if power == 1 else "-.", label=name)
    if any(v > 0 for series in groups.values() for c, *_ in lines for v in series.get(c, [])):
        logs.set_xscale("log")  # (all-zero counts have nothing to put on logarithmic axes)
        logs.set_yscale("log")
    linear.set_ylim(bottom=0)
    for ax, title in ((linear, "Periodic update and total messages (Figure 14)"), (logs, "The same, log-log")):
        ax.set_xlabel("starting UAVs")
        ax.set_ylabel("messages")
        ax.set_title(title)
        ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
    _save(fig, path)
    return drawn


def sweep_table(groups: Mapping[str, Mapping[str, list[float]]], stated: bool) -> list[dict[str, Any]]:
    """The figures' data: one row per algorithm and fleet size (means over the runs, collided's range)."""
    rows = []
    for avoid, series in groups.items():
        for i, n in enumerate(series["uavs"]):
            row: dict[str, Any] = {"avoid": avoid, "uavs": int(n), "runs": int(series["runs"][i])}
            for c in TABLE_COLUMNS:
                if c in series:
                    row[c] = round(series[c][i], 4)
            row["collided_range"] = f"{series['collided_min'][i]:g}-{series['collided_max'][i]:g}"
            if stated:
                paper = PAPER3_STATED["percent_collided"].get(int(n))
                row["paper_percent_collided"] = "" if paper is None else paper
            rows.append(row)
    return rows


def growth_exponent(uavs: Sequence[float], values: Sequence[float]) -> float | None:
    """The slope of log(values) against log(uavs) (least squares over the positive values), None if under 2."""
    x, y = np.asarray(uavs, float), np.asarray(values, float)
    keep = (x > 0) & (y > 0) if y.size == x.size else np.zeros(0, bool)
    if keep.sum() < 2:
        return None
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def sweep_report(csv_path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    """Figures 12-14 of a sweep (one line per algorithm, the paper's points on a paper3 sweep), and the table."""
    groups = read_sweep(csv_path)
    stated = is_paper3(csv_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Series] = {
        "collided.png": _by_algorithm(groups, "collided", "collided UAVs", "Collided vs starting UAVs (Figure 12)",
                                      out / "collided.png", PAPER3_STATED["collided"] if stated else None),
        "percent_collided.png": _by_algorithm(groups, "percent_collided", "collided (%)",
                                              "Percentage of UAVs collided (Figure 13)", out / "percent_collided.png",
                                              PAPER3_STATED["percent_collided"] if stated else None),
        "messages.png": _messages(groups, out / "messages.png"),
    }
    if all("flight_time_overhead" in g for g in groups.values()):
        figures["flight_time_overhead.png"] = _by_algorithm(
            groups, "flight_time_overhead", "flight time / straight-line time",
            "Flight-time overhead per sense-and-avoid algorithm", out / "flight_time_overhead.png", None,
            from_zero=False)
    table = sweep_table(groups, stated)
    with open(out / "table.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(table[0]) if table else ["avoid", "uavs"])
        writer.writeheader()
        writer.writerows(table)
    runs = int(sum(sum(g["runs"]) for g in groups.values()))
    summary: dict[str, Any] = {"runs": runs, "table": "table.csv"}
    for avoid, series in groups.items():
        for column in ("periodic_messages", "received_messages", "total_messages"):
            exponent = growth_exponent(series["uavs"], series.get(column, []))
            if exponent is not None:
                summary[f"{column} grow as N^ ({avoid})"] = round(exponent, 2)
    _index(out, f"UTSim sweep {Path(csv_path).name}", figures, summary, table)
    return figures


# --- index.html ------------------------------------------------------------------------

def _index(out: Path, title: str, figures: Mapping[str, Series], summary: Mapping[str, Any],
           table: Sequence[Mapping[str, Any]] = ()) -> Path:
    grid = ""
    if table:
        head = "".join(f"<th>{html.escape(str(k))}</th>" for k in table[0])
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row.values()) + "</tr>"
                       for row in table)
        grid = f"<table class='data'><tr>{head}</tr>{body}</table>"
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(json.dumps(v) if isinstance(v, (dict, list)) else str(v))}</td></tr>"
                   for k, v in summary.items() if k != "final_positions")
    images = "".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(f)}"><figcaption>{html.escape(f)}'
                     "</figcaption></figure>" for f in figures)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>"
            "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}th,td{border:1px solid #ccc;"
            "padding:2px 8px;text-align:left}img{max-width:100%}figure{margin:1em 0}</style></head><body>"
            f"<h1>{html.escape(title)}</h1><table>{rows}</table>{grid}{images}</body></html>\n")
    path = out / "index.html"
    path.write_text(page)
    return path


def report(source: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    """A run directory (or its run.mcap), a study folder or a sweep CSV, into PNGs and index.html under `out_dir`."""
    src = Path(source)
    if not src.exists():
        raise ReportError(f"{src}: no such file or directory")
    if src.is_file() and src.suffix.lower() == ".csv":
        return sweep_report(src, out_dir)
    if is_study(src):
        figures, table = study_report(src, out_dir)
        cases = max(0, sum(1 for _ in open(src / "results.csv")) - 1)
        _index(Path(out_dir), f"UTSim study {src.name}", figures,
               {"cases": cases, "points": "mean and 95 % Student t interval over the seeds (table.csv)"}, table)
        return figures
    return run_report(src, out_dir)
