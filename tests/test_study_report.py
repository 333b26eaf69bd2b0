"""`utsim report DIR` of a study folder: summary.csv drawn as means with their 95 % intervals, one line per algorithm."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from helpers.commands import utsim

from readers.report import report
from readers.study_report import StudyReportError, lines, study_report, x_factor

SUMMARY = """uavs,avoid,metric,n,mean,sd,ci95_low,ci95_high
20,none,collided,5,2.0,1.0,0.758,3.242
20,mvp,collided,5,1.0,1.0,-0.242,2.242
200,none,collided,5,100.0,10.0,87.583,112.417
200,mvp,collided,4,60.0,10.0,44.088,75.912
20,none,los,5,30.0,3.0,26.275,33.725
20,mvp,los,5,20.0,2.0,17.517,22.483
200,none,los,1,300.0,,,
200,mvp,los,5,200.0,,,
"""


def _study(folder: Path, generator: str = "paper3") -> Path:
    folder.mkdir(parents=True)
    (folder / "summary.csv").write_text(SUMMARY)
    (folder / "results.csv").write_text("case_id,uavs,avoid,seed,collided\n" + "".join(
        f"c{i},20,none,{i},2\n" for i in range(5)))
    (folder / "study.json").write_text(json.dumps({"scenario": {"generator": generator,
                                                                "arguments": {"area_m": 1000}}}))
    return folder


def test_each_point_is_the_mean_with_its_interval_and_seeds_one_line_per_algorithm(tmp_path: Path) -> None:
    figures, table = study_report(_study(tmp_path / "study"), tmp_path / "out")
    collided = figures["collided.png"]
    assert set(collided) == {"none", "mvp", "paper"}  # the paper's stated points on its third scenario
    assert collided["mvp"] == {"x": [20.0, 200.0], "mean": [1.0, 60.0], "ci95_low": [-0.242, 44.088],
                               "ci95_high": [2.242, 75.912], "n": [5, 4]}
    assert collided["paper"] == {"x": [200, 750], "mean": [100.0, 585.0]}
    los = figures["los.png"]
    assert los["none"]["n"] == [5, 1] and los["none"]["ci95_low"] == [26.275, None]  # one seed: no interval
    assert "paper" not in los
    assert {"collided.png", "los.png"} == set(figures)  # only what the study measured
    assert len(table) == 8 and table[6] == {"uavs": "200", "avoid": "none", "metric": "los", "n": "1",
                                           "mean": "300.0", "ci95": ""}
    with open(tmp_path / "out" / "table.csv", newline="") as stream:
        assert len(list(csv.DictReader(stream))) == 8


def test_the_x_axis_is_the_fleet_size_else_a_numeric_factor_else_the_first_as_categories() -> None:
    rows = [{"speed": "3", "avoid": "none", "metric": "los", "n": "2", "mean": "1", "ci95_low": "0", "ci95_high": "2"},
            {"speed": "6", "avoid": "none", "metric": "los", "n": "2", "mean": "2", "ci95_low": "1", "ci95_high": "3"}]
    assert x_factor(["avoid", "speed"], rows) == ("speed", True)
    assert x_factor(["avoid"], rows) == ("avoid", False)
    assert x_factor(["uavs", "avoid"], [{**r, "uavs": "10"} for r in rows]) == ("uavs", True)
    [(name, points)] = lines(["avoid", "speed"], rows, "los").items()
    assert name == "none" and [(p.x, p.mean, p.low, p.high) for p in points] == [(3, 1, 0, 2), (6, 2, 1, 3)]


def test_utsim_report_draws_a_study_folder_and_names_a_broken_one(tmp_path: Path) -> None:
    study = _study(tmp_path / "study", generator="random")
    done = utsim(["report", str(study), "--out", str(tmp_path / "out")], timeout_s=60)
    assert done.returncode == 0, done.stderr
    page = (tmp_path / "out" / "index.html").read_text()
    assert 'src="collided.png"' in page and "95 % Student t interval" in page
    figures = report(study, tmp_path / "again")
    assert "paper" not in figures["collided.png"]  # not the paper's scenario as published
    (study / "summary.csv").write_text("uavs,metric,n\n20,collided,5\n")
    with pytest.raises(StudyReportError, match="lacks column"):
        report(study, tmp_path / "broken")
