"""`utsim report RUN_DIR_OR_SWEEP_CSV --out DIR`: the paper's figures as PNGs and an index.html.

For a run directory (``run.mcap`` and ``summary.json`` as `utsim run` leaves them) the
logs are derived from the recording (:mod:`utsim.logs`, written to ``DIR/logs``) and
plotted:

* ``timeline_<uav>.png``: every event and message of one UAV over time (paper Figure 8);
* ``periodic.png``: periodic messages transmitted per period, over time (Figure 10;
  the period is the scenario's ``periodic_period_s``);
* ``active.png``: active UAVs over time (the active-UAVs log);
* ``trajectories.png``: top-down x/y tracks of the UAVs over the buildings' footprints.

A sweep CSV (one row per run of one scenario at different fleet sizes) has the columns

``uavs``               UAVs at the start of the run
``collided``           UAVs that collided during the run
``percent_collided``   100 * collided / uavs
``periodic_messages``  periodic messages transmitted
``total_messages``     messages transmitted, of every type

(:func:`sweep_row` makes one from a summary.json) and gives ``collided.png`` (Figure 12),
``percent_collided.png`` (Figure 13) and ``messages.png`` (Figure 14). A CSV of `utsim sweep`
also has ``avoid`` (the sense-and-avoid algorithm), ``seed`` and ``flight_time_overhead``; it
gives ``collided_by_avoid.png``, ``percent_collided_by_avoid.png`` and
``flight_time_overhead.png``: one line per algorithm, means over seeds.

Every plotting function returns the data series it drew, so tests compare them with the logs.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from utsim.errors import UtsimError  # noqa: E402
from utsim.logs import Logs, derive, scenario_of  # noqa: E402
from utsim.recording import decoded  # noqa: E402
from utsim.scenario import Scenario  # noqa: E402

SWEEP_COLUMNS = ("uavs", "collided", "percent_collided", "periodic_messages", "total_messages")
MAX_TIMELINES = 20
DPI = 110

Series = dict[str, Any]


class ReportError(UtsimError):
    """Input a report cannot be made from."""


def sweep_row(summary: Mapping[str, Any]) -> dict[str, float]:
    """One sweep CSV row from a run's summary.json."""
    uavs = int(summary["uavs"])
    collided = int(summary["collided"])
    messages = summary.get("messages", {})
    return {"uavs": uavs, "collided": collided,
            "percent_collided": round(100.0 * collided / uavs, 3) if uavs else 0.0,
            "periodic_messages": int(messages.get("periodic", 0)), "total_messages": int(messages.get("sent", 0))}


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "uav"


# --- one run ---------------------------------------------------------------------------

EVENT_ORDER = ("sent", "received", "detected", "out_of_range", "took_off", "landed", "powered_on", "powered_off",
               "plan_done", "emergency", "collided")
EVENT_COLOURS = {"sent": "tab:blue", "received": "tab:green", "detected": "tab:purple", "out_of_range": "tab:gray",
                 "collided": "tab:red", "emergency": "gold", "landed": "tab:brown", "took_off": "tab:cyan",
                 "plan_done": "black", "powered_on": "tab:olive", "powered_off": "tab:pink"}


def plot_timeline(uav: str, rows: Sequence[Sequence[Any]], path: Path) -> Series:
    """Figure 8: one row of markers per kind of event of one UAV. Returns {event: [time_s, ...]}."""
    series: Series = {}
    for time_s, event, *_ in rows:
        series.setdefault(event, []).append(float(time_s))
    kinds = [k for k in EVENT_ORDER if k in series] + sorted(set(series) - set(EVENT_ORDER))
    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.45 * max(len(kinds), 1)))
    for y, kind in enumerate(kinds):
        ax.scatter(series[kind], [y] * len(series[kind]), s=36, marker="|" if kind in ("sent", "received") else "o",
                   color=EVENT_COLOURS.get(kind, "tab:orange"), linewidths=2, zorder=3)
    labels: dict[tuple[float, str], list[str]] = {}
    for time_s, event, other, *_ in rows:
        if event in ("detected", "out_of_range", "collided", "received") and other:
            names = labels.setdefault((float(time_s), event), [])
            if str(other) not in names:
                names.append(str(other))
    for (time_s, event), names in labels.items():
        ax.annotate(", ".join(names), (time_s, kinds.index(event)), xytext=(2, 5), textcoords="offset points",
                    fontsize=7, rotation=30)
    ax.set_yticks(range(len(kinds)), kinds)
    ax.set_ylim(-0.7, len(kinds) - 0.3)
    ax.set_xlabel("sim time (s)")
    ax.set_title(f"Message and event log of {uav}")
    ax.grid(axis="x", alpha=0.3)
    _save(fig, path)
    return series


def plot_periodic(messages: Sequence[Sequence[Any]], period_s: float, path: Path) -> Series:
    """Figure 10: periodic messages transmitted in each period [k*p, (k+1)*p). Returns {"start_s", "count"}."""
    times = np.array([float(r[0]) for r in messages if r[2] == "periodic"])
    last = float(times.max()) if times.size else 0.0
    bins = np.arange(0.0, (math.floor(last / period_s) + 2) * period_s, period_s)
    counts, _ = np.histogram(times, bins=bins)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(bins[:-1], counts, marker="o", drawstyle="steps-post")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel(f"periodic messages per {period_s:g} s")
    ax.set_title("Periodic update messages")
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {"start_s": bins[:-1].tolist(), "count": counts.tolist()}


def plot_active(active: Sequence[Sequence[Any]], path: Path) -> Series:
    t = [float(r[0]) for r in active]
    n = [int(r[1]) for r in active]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, n, drawstyle="steps-post")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("active UAVs")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {"time_s": t, "active": n}


def plot_trajectories(tracks: Mapping[str, np.ndarray], scenario: Scenario | None, path: Path) -> Series:
    """Top-down map: each UAV's (K, 2) x/y track and the footprints of the passive objects."""
    from utsim.foxglove import _yaw_corners

    fig, ax = plt.subplots(figsize=(7, 7))
    objects = scenario.objects if scenario else ()
    for obj in objects:
        ring = _yaw_corners(obj.position, obj.half_extents, obj.orientation)
        ax.add_patch(Polygon(ring, closed=True, facecolor="0.75", edgecolor="0.35"))
        ax.annotate(obj.name, obj.position[:2], ha="center", va="center", fontsize=7)
    for station in scenario.stations if scenario else ():
        ax.plot(*station.position[:2], marker="s", color="tab:green")
        ax.annotate(station.name, station.position[:2], xytext=(4, 4), textcoords="offset points", fontsize=7)
    for name, track in tracks.items():
        if not len(track):
            continue
        (line,) = ax.plot(track[:, 0], track[:, 1], label=name)
        ax.plot(track[0, 0], track[0, 1], "o", color=line.get_color())
        ax.plot(track[-1, 0], track[-1, 1], "x", color=line.get_color())
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("Trajectories (o start, x end)")
    if tracks:
        ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {name: track.copy() for name, track in tracks.items()}


def tracks(mcap_path: str | os.PathLike[str], names: Mapping[int, str], max_uavs: int = 200) -> dict[str, np.ndarray]:
    """(K, 2) x/y of each UAV from its StateFrames, one point every 0.2 s of sim time."""
    points: dict[int, list[np.ndarray]] = {}
    next_ns = 0
    for log_ns, frame in decoded(mcap_path, "StateFrame"):
        if log_ns < next_ns:
            continue
        next_ns = log_ns + 200_000_000
        for row, uav_id in enumerate(frame.ids[:max_uavs].tolist()):
            points.setdefault(uav_id, []).append(frame.position[row, :2].astype(np.float64))
    return {names.get(i, f"uav{i}"): np.array(p) for i, p in sorted(points.items())}


def run_report(run_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    """Every figure of one run; returns {png file name: plotted series}."""
    run = Path(run_dir)
    mcap_path = run / "run.mcap" if run.is_dir() else run
    if not mcap_path.is_file():
        raise ReportError(f"{run}: no run.mcap (give a run directory, its run.mcap, or a sweep CSV)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    logs: Logs = derive(mcap_path)
    logs.write(out / "logs")
    scenario = scenario_of(mcap_path)
    period = scenario.periodic_period_s if scenario else 5.0
    figures: dict[str, Series] = {}
    uav_tables = [t for t in logs.tables if t.startswith("uav/")]
    for table in uav_tables[:MAX_TIMELINES]:
        name = table.removeprefix("uav/")
        file = f"timeline_{_slug(name)}.png"
        figures[file] = plot_timeline(name, logs.tables[table], out / file)
    figures["periodic.png"] = plot_periodic(logs.tables["messages"], period, out / "periodic.png")
    figures["active.png"] = plot_active(logs.tables["active_uavs"], out / "active.png")
    figures["trajectories.png"] = plot_trajectories(tracks(mcap_path, logs.uav_names), scenario,
                                                    out / "trajectories.png")
    summary_path = run / "summary.json" if run.is_dir() else run.parent / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    _index(out, f"UTSim run {summary.get('run_id', run.name)}", figures, summary)
    return figures


# --- a sweep ----------------------------------------------------------------------------

def read_sweep(path: str | os.PathLike[str]) -> dict[str, list[float]]:
    """The sweep CSV's columns, sorted by uavs; ReportError naming what is missing or malformed."""
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        missing = [c for c in SWEEP_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ReportError(f"{path}: sweep CSV lacks column(s) {', '.join(missing)} "
                              f"(expected {','.join(SWEEP_COLUMNS)})")
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[c]) for c in SWEEP_COLUMNS])
            except (TypeError, ValueError):
                raise ReportError(f"{path}:{line}: expected numbers in {','.join(SWEEP_COLUMNS)}") from None
    rows.sort(key=lambda r: r[0])
    return {c: [r[i] for r in rows] for i, c in enumerate(SWEEP_COLUMNS)}


def _xy(x: Sequence[float], ys: Mapping[str, Sequence[float]], xlabel: str, ylabel: str, title: str,
        path: Path) -> Series:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, y in ys.items():
        ax.plot(x, y, marker="o", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if len(ys) > 1:
        ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)
    return {"uavs": list(x), **{k: list(v) for k, v in ys.items()}}


def sweep_report(csv_path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    sweep = read_sweep(csv_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    x = sweep["uavs"]
    figures = {
        "collided.png": _xy(x, {"collided": sweep["collided"]}, "starting UAVs", "collided UAVs",
                            "Collided vs starting UAVs", out / "collided.png"),
        "percent_collided.png": _xy(x, {"percent_collided": sweep["percent_collided"]}, "starting UAVs",
                                    "collided (%)", "Percentage of UAVs collided", out / "percent_collided.png"),
        "messages.png": _xy(x, {"periodic_messages": sweep["periodic_messages"],
                                "total_messages": sweep["total_messages"]}, "starting UAVs", "messages",
                            "Periodic and total messages", out / "messages.png"),
    }
    by_avoid = read_sweep_by_avoid(csv_path)
    if by_avoid:
        figures.update(_per_algorithm(by_avoid, out))
    _index(out, f"UTSim sweep {Path(csv_path).name}", figures, {"runs": len(x)})
    return figures


def read_sweep_by_avoid(path: str | os.PathLike[str]) -> dict[str, dict[str, list[float]]]:
    """Per `avoid` column value (utsim sweep), each numeric column's mean over seeds by fleet size; {} without it."""
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        if "avoid" not in (reader.fieldnames or []):
            return {}
        columns = [c for c in (reader.fieldnames or []) if c not in ("avoid", "seed", "uavs")]
        groups: dict[str, dict[float, list[dict[str, float]]]] = {}
        for line, row in enumerate(reader, start=2):
            try:
                values = {c: float(row[c]) for c in columns if row.get(c) not in (None, "")}
                uavs = float(row["uavs"])
            except ValueError:
                raise ReportError(f"{path}:{line}: expected numbers in {','.join(columns)}") from None
            groups.setdefault(row["avoid"], {}).setdefault(uavs, []).append(values)
    out: dict[str, dict[str, list[float]]] = {}
    for avoid, by_n in groups.items():
        sizes = sorted(by_n)
        series: dict[str, list[float]] = {"uavs": sizes}
        for c in columns:
            series[c] = [float(np.mean([r[c] for r in by_n[n] if c in r] or [math.nan])) for n in sizes]
        out[avoid] = series
    return out


def _per_algorithm(by_avoid: Mapping[str, Mapping[str, list[float]]], out: Path) -> dict[str, Series]:
    """Collisions (count and %) and flight-time overhead by fleet size, one line per algorithm."""
    figures: dict[str, Series] = {}
    for column, file, ylabel, title in (
            ("collided", "collided_by_avoid.png", "collided UAVs", "Collisions per sense-and-avoid algorithm"),
            ("percent_collided", "percent_collided_by_avoid.png", "collided (%)",
             "Percentage collided per sense-and-avoid algorithm"),
            ("flight_time_overhead", "flight_time_overhead.png", "flight time / straight-line time",
             "Flight-time overhead per sense-and-avoid algorithm")):
        if not all(column in series for series in by_avoid.values()):
            continue
        fig, ax = plt.subplots(figsize=(7, 4.5))
        drawn: Series = {}
        for avoid, series in sorted(by_avoid.items()):
            ax.plot(series["uavs"], series[column], marker="o", label=avoid)
            drawn[avoid] = {"uavs": list(series["uavs"]), column: list(series[column])}
        ax.set_xlabel("starting UAVs")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(title="avoid")
        ax.grid(alpha=0.3)
        _save(fig, out / file)
        figures[file] = drawn
    return figures


# --- index.html ------------------------------------------------------------------------

def _index(out: Path, title: str, figures: Mapping[str, Series], summary: Mapping[str, Any]) -> Path:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(json.dumps(v) if isinstance(v, (dict, list)) else str(v))}</td></tr>"
                   for k, v in summary.items() if k != "final_positions")
    images = "".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(f)}"><figcaption>{html.escape(f)}'
                     "</figcaption></figure>" for f in figures)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>"
            "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}th,td{border:1px solid #ccc;"
            "padding:2px 8px;text-align:left}img{max-width:100%}figure{margin:1em 0}</style></head><body>"
            f"<h1>{html.escape(title)}</h1><table>{rows}</table>{images}</body></html>\n")
    path = out / "index.html"
    path.write_text(page)
    return path


def report(source: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> dict[str, Series]:
    """A run directory (or its run.mcap) or a sweep CSV, into PNGs and index.html under `out_dir`."""
    src = Path(source)
    if not src.exists():
        raise ReportError(f"{src}: no such file or directory")
    if src.is_file() and src.suffix.lower() == ".csv":
        return sweep_report(src, out_dir)
    return run_report(src, out_dir)
