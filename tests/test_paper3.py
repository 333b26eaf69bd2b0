"""The paper's third scenario as published: the generator, the calibration of the UAV size, a small sweep."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import ROOT, utsim
from scipy.spatial.distance import pdist

from utsim.scenario import load
from utsim.scenario.generate import PAPER3_UAV_SIZE_M, START_CLEARANCE_M, paper3_scenario

SCRIPT = ROOT / "benchmarks" / "paper3.py"
SIM_BAND_UAVS = 4
"""How far the simulator's collided count may be from the model's on the same scenario (docs/paper3.md)."""


def _model():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("paper3_model", SCRIPT)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["paper3_model"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("size", [None, 5.0])
def test_generate_paper3_writes_the_calibrated_uav_and_spaces_starts_for_its_size(tmp_path: Path,
                                                                                 size: float | None) -> None:
    out = tmp_path / "paper3.xml"
    done = utsim(["generate", "paper3", "--uavs", "400", "--seed", "3", "--out", str(out),
                  *(["--uav-size", str(size)] if size else [])], timeout_s=60)
    assert done.returncode == 0, done.stderr
    scenario = load(out)
    across = size or PAPER3_UAV_SIZE_M
    assert len(scenario.uavs) == 400 and {u.type.name for u in scenario.uavs} == {"paper3Drone"}
    kind = scenario.uavs[0].type
    assert kind.radius_m == pytest.approx(across / 2)
    assert kind.processing_radius_m == kind.sensing_range_m == 20.0  # messages processed within R_sensing
    starts = np.array([u.position for u in scenario.uavs])
    assert np.all(starts[:, 2] == 50.0) and np.abs(starts[:, :2]).max() <= 500.0
    assert pdist(starts).min() >= across + START_CLEARANCE_M - 0.01  # positions are written to 1 cm


def _brute_force_collided(flights, size_m: float, step_s: float = 0.005) -> int:  # type: ignore[no-untyped-def]
    """Fine time steps: every step, pairs of UAVs still in the sky closer than size_m leave it."""
    n = flights.start.shape[0]
    gone = np.zeros(n, bool)
    rows = np.arange(n)
    for t in np.arange(0.0, float(flights.arrival_s.max()) + step_s, step_s):
        p = flights.at(np.full(n, t), rows)
        alive = np.flatnonzero(~gone)
        d = np.linalg.norm(p[alive, None] - p[None, alive], axis=2)
        i, j = np.nonzero(np.triu(d < size_m, 1))
        gone[alive[i]] = gone[alive[j]] = True
    return int(gone.sum())


def test_the_models_first_contacts_agree_with_fine_time_steps() -> None:
    model = _model()
    for seed in (1, 2, 3):
        flights = model.Flights.of(paper3_scenario(40, seed, 4.0, area_m=120.0))
        assert model.collided(flights, 4.0) == _brute_force_collided(flights, 4.0)


def test_the_calibration_finds_the_shipped_size_from_the_papers_two_points(tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    done = subprocess.run([sys.executable, str(SCRIPT), "fit", "--seeds", "5", "--sizes", "2:4:0.5",
                           "--refine", "0.1", "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    fit = json.loads(out.read_text())
    assert fit["points"] == {"200": 50.0, "750": 78.0}
    assert abs(fit["fitted_size_m"] - PAPER3_UAV_SIZE_M) <= 0.3
    assert all(abs(r) <= 5.0 for r in fit["residual_points"].values())
    # the percentage grows with the size at both fleet sizes (what makes the fit well posed)
    for n in ("200", "750"):
        assert np.all(np.diff(fit["percent_by_size"][n]) > 0)


def test_a_small_paper3_sweep_matches_the_calibrated_model_and_its_report_tables_it(
        tmp_path: Path, no_orphans: list[str]) -> None:
    model = _model()
    out = tmp_path / "sweep"
    no_orphans.append(str(out))
    done = utsim(["--log-level", "WARNING", "sweep", "--preset", "paper3", "--uavs", "30,60", "--area", "300",
                  "--seeds", "1", "--jobs", "2", "--out", str(out)], timeout_s=400)
    assert done.returncode == 0, done.stderr
    with open(out / "sweep.csv", newline="") as stream:
        rows = {int(r["uavs"]): r for r in csv.DictReader(stream)}
    assert sorted(rows) == [30, 60]
    for n, row in rows.items():
        assert row["preset"] == "paper3" and float(row["uav_size_m"]) == PAPER3_UAV_SIZE_M
        scenario = load(out / "runs" / f"n{n}-none-s1" / "scenario.xml")
        expected = model.collided(model.Flights.of(scenario), PAPER3_UAV_SIZE_M)
        assert abs(int(row["collided"]) - expected) <= SIM_BAND_UAVS, (n, row["collided"], expected)
        assert int(row["total_messages"]) == int(row["sent_messages"]) + int(row["received_messages"])
        assert int(row["received_messages"]) > 0 and int(row["periodic_messages"]) > 0
    assert int(rows[60]["collided"]) > int(rows[30]["collided"])
    report = tmp_path / "report"
    made = utsim(["report", str(out / "sweep.csv"), "--out", str(report)], timeout_s=120)
    assert made.returncode == 0, made.stderr
    with open(report / "table.csv", newline="") as stream:
        table = {int(r["uavs"]): r for r in csv.DictReader(stream)}
    for n, row in rows.items():
        for column in ("collided", "percent_collided", "periodic_messages", "total_messages"):
            assert float(table[n][column]) == pytest.approx(float(row[column]))
    assert "paper_percent_collided" not in table[30]  # a 300 m square is not the paper's
