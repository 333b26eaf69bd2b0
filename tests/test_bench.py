"""`utsim bench` smoke (the figures themselves belong to benchmarks/, not to tests) and split fleets."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from helpers.commands import BASIC, ROOT, rid, utsim

from utsim.recording import decoded

KEYS = {"uavs", "sim_s", "wall_s", "realtime_factor", "peak_rss_mb_total", "processes", "stage_ms_per_tick",
        "messages_per_s", "deliveries_per_s", "mcap_bytes_per_sim_s"}


def test_bench_smoke_with_200_uavs(tmp_path: Path) -> None:
    result = utsim(["bench", "--uavs", "200", "--duration", "2", "--out", str(tmp_path)], timeout_s=300)
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert KEYS <= set(figures)
    assert figures["uavs"] == 200 and figures["sim_s"] == 2.0 and figures["realtime_factor"] > 0
    assert set(figures["processes"]) == {"world", "medium", "agents", "recorder"}
    assert {"world.physics", "world.sensing", "world.collisions", "world.publish", "medium.deliveries",
            "recorder.write"} <= set(figures["stage_ms_per_tick"])
    assert figures["messages_per_s"] > 0 and figures["deliveries_per_s"] > 0
    assert figures["out_dir"] == str(tmp_path) and (tmp_path / "run.mcap").is_file()

    # The services replayed in-process from the recording publish what they published in the run.
    replay = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "services.py"), str(tmp_path / "run.mcap"),
                             "--skip", "5", "--repeat", "1", "--json"], capture_output=True, text=True, timeout=300,
                            cwd=ROOT)
    assert replay.returncode == 0, replay.stderr
    services = json.loads(replay.stdout.strip().splitlines()[-1])
    assert services["uavs"] == 200 and services["ticks"] == 21 - 5
    assert set(services["ms_per_tick"]) == {"world", "agents", "medium", "recorder"}
    assert all(ms > 0 for ms in services["ms_per_tick"].values())
    assert services["as_recorded"] == {"world": True, "agents": True, "medium": True, "recorder": None}
    compared = {line.split()[0]: int(line.split("(")[1].split()[0]) for line in replay.stdout.splitlines()
                if "ticks compared" in line}
    assert compared == {"world": 20, "agents": 21, "medium": 21}  # every 0.1 s tick of the 2 s run


def test_bench_without_out_leaves_no_folder_behind(tmp_path: Path) -> None:
    temp = tmp_path / "tmp"
    temp.mkdir()
    result = utsim(["bench", "--uavs", "20", "--duration", "0.5"], timeout_s=300,
                   env={**os.environ, "TMPDIR": str(temp)})
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert figures["out_dir"] is None and figures["mcap_bytes_per_sim_s"] > 0
    assert not [p for p in temp.iterdir() if p.name.startswith("utsim-bench-")]


def test_a_fleet_split_over_agent_hosts_flies_as_one(tmp_path: Path, no_orphans: list[str]) -> None:
    no_orphans.append(rid("split-hosts"))
    result = utsim(["run", str(BASIC), "--out", str(tmp_path), "--agent-hosts", "2", "--run-id", rid("split-hosts")])
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["exit_codes"]) == {"world", "medium", "agents-0", "agents-1", "recorder"}
    *_, (_, last) = decoded(tmp_path / "run.mcap", "StateFrame")
    assert sorted(last.answered) == ["agents/agents-0", "agents/agents-1", "medium/medium"]
    targets = np.array([[88.0, -76.4, 50.0], [71.5, 44.4, 55.0], [-5.4, -88.0, 45.0]])
    assert (np.linalg.norm(last.position - targets, axis=1) < 1.0).all()
