"""`utsim bench`: the full pipeline on a generated third-paper-scenario fleet (or a given scenario), measured.

World, medium, agent host(s) and recorder run as separate processes over zenoh, in
lockstep, with recording on, exactly as `utsim run` runs them. The last line printed is
one JSON object: throughput (sim seconds per wall second while ticking), the wall time of
the whole run (start-up and summary included), per-process CPU
and peak memory (sampled), each service's per-tick stage costs, message and delivery
rates, and recording size.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import psutil

from cli.run import Child, RunOptions, run
from utsim.errors import RunError
from utsim.scenario import dumps, load
from utsim.scenario.generate import density_area_m, random_scenario

SAMPLE_S = 0.25


class _Sampler:
    """Peak RSS and CPU time of each child process, sampled while the run goes."""

    def __init__(self) -> None:
        self.peak_rss: dict[str, int] = {}
        self.cpu_s: dict[str, float] = {}
        self._procs: dict[int, psutil.Process] = {}
        self._last = 0.0

    def __call__(self, children: list[Child]) -> None:
        now = time.monotonic()
        if now - self._last < SAMPLE_S:
            return
        self._last = now
        for child in children:
            try:
                proc = self._procs.setdefault(child.process.pid, psutil.Process(child.process.pid))
                with proc.oneshot():
                    rss = proc.memory_info().rss
                    times = proc.cpu_times()
            except psutil.Error:
                continue
            self.peak_rss[child.role] = max(self.peak_rss.get(child.role, 0), rss)
            self.cpu_s[child.role] = times.user + times.system


def at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number no smaller than `low` (the benchmark scripts' counts)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from exc
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is below {low}")
        return value
    return parse


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {psutil.virtual_memory().total / 2**30:.0f} GiB"


@dataclass(frozen=True)
class BenchCase:
    """What to run: a generated fleet of `uavs` (at the paper's density unless `area_m`), or `scenario`."""

    uavs: int = 0
    duration_s: float | None = 20.0
    """Sim seconds to run (None: the scenario's own end)."""
    area_m: float | None = None
    agent_hosts: int = 1
    seed: int = 1
    scenario: str | None = None
    """A scenario file instead of a generated fleet."""
    control_period_s: float | None = None
    """Overrides the scenario's control period (None: its own, 0.1 s for a generated fleet)."""


def bench(case: BenchCase, out_dir: str | None = None) -> dict[str, Any]:
    """Run the benchmark and return its figures (see the module docstring).

    The run (scenario, recording, logs) is kept in `out_dir`; without one it goes in a
    temporary folder that is removed afterwards.
    """
    if out_dir:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        return _measure(case, Path(out_dir), keep=True)
    with tempfile.TemporaryDirectory(prefix=f"utsim-bench-{case.uavs}-") as folder:
        return _measure(case, Path(folder), keep=False)


def _measure(case: BenchCase, workdir: Path, keep: bool) -> dict[str, Any]:
    if case.scenario is not None:
        scenario_path = Path(case.scenario)
        uavs, area = len(load(scenario_path).uavs), None
    else:
        uavs = case.uavs
        area = case.area_m if case.area_m is not None else max(density_area_m(uavs), 100.0)
        scenario_path = workdir / "scenario.xml"
        scenario_path.write_bytes(dumps(random_scenario(uavs, area, 50.0, case.seed, period_s=1.0)))
    sampler = _Sampler()
    started = time.monotonic()
    code = run(RunOptions(str(scenario_path), str(workdir), until_s=case.duration_s, agent_hosts=case.agent_hosts,
                          control_period_s=case.control_period_s, log_level="WARNING",
                          run_id=f"bench-{uavs}-{os.getpid()}", replace=True), watch=sampler)  # --out: a scratch folder
    total_wall = time.monotonic() - started
    if code != 0:
        where = f"logs in {workdir / 'logs'}" if keep else "run it again with --out DIR to keep its logs"
        raise RunError(f"the benchmark run failed (exit {code}); {where}")
    summary = json.loads((workdir / "summary.json").read_text())
    stages: dict[str, float] = {}
    ticking = total_wall
    for path in sorted((workdir / "logs").glob("*.stats.json")):
        role = path.name.removesuffix(".stats.json")
        stats = json.loads(path.read_text())
        for stage, ms in stats["ms_per_tick"].items():
            stages[f"{role}.{stage}"] = ms
        if role == "world" and stats["ticking_wall_s"]:
            ticking = stats["ticking_wall_s"]
    sim_s = summary["sim_time_s"]
    mcap = workdir / "run.mcap"
    messages = summary["messages"]
    frames = json.loads((workdir / "logs" / "world.stats.json").read_text())["ticks"]
    return {
        "uavs": uavs,
        "scenario": Path(case.scenario).name if case.scenario else None,
        "area_m": round(area, 1) if area is not None else None,
        "agent_hosts": case.agent_hosts,
        "control_period_s": summary.get("control_period_s"),
        "ticks": frames,
        "sim_s": sim_s,
        "wall_s": round(ticking, 3),
        "wall_s_with_startup": round(total_wall, 3),
        "realtime_factor": round(sim_s / ticking, 3) if ticking else None,
        "peak_rss_mb_total": round(sum(sampler.peak_rss.values()) / 2**20, 1),
        "processes": {role: {"cpu_s": round(sampler.cpu_s.get(role, 0.0), 2),
                             "peak_rss_mb": round(sampler.peak_rss.get(role, 0) / 2**20, 1)}
                      for role in sampler.peak_rss},
        "stage_ms_per_tick": stages,
        "messages_per_s": round(messages["sent"] / ticking, 1) if ticking else None,
        "deliveries_per_s": round(messages["delivered"] / ticking, 1) if ticking else None,
        "mcap_bytes_per_sim_s": round(mcap.stat().st_size / sim_s) if sim_s else None,
        "collided": summary["collided"],
        "machine": machine(),
        "out_dir": str(workdir) if keep else None,
    }


def main(case: BenchCase, out_dir: str | None) -> int:
    print(json.dumps(bench(case, out_dir)))
    return 0


