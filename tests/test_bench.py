"""`utsim bench` smoke (the figures themselves belong to benchmarks/, not to tests) and split fleets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from conftest import BASIC, rid, utsim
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
