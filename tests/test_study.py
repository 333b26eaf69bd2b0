"""`utsim study run`: study files, factors, case ids, resuming, failed cases, the results and summary tables."""

from __future__ import annotations

import csv
import math
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import pytest
from helpers.commands import BASIC, on_a_terminal, start, utsim

from cli.studies import cases
from cli.studies.aggregate import summarise
from cli.studies.cases import build, plan
from cli.studies.stats import t_interval
from cli.studies.study_file import read_study, toml_value
from utsim.scenario import Scenario, SetSpeed, dumps, load, loads

SMALL = """\
[study]
name = "small"

[scenario]
generator = "random"
uavs = 4
area_m = 60

[factors]
avoid = ["none", "mvp"]
seed = {seeds}

[run]
until_s = 3
"""
"""2 algorithms x 3 seeds of 4 UAVs in a 60 m square for 3 s of sim time: 6 cases of about 3 s each."""


def write(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def wait_for(what: str, done: Callable[[], bool], timeout_s: float = 120.0) -> None:
    """Poll `done` until it holds; fail naming `what` when it does not within `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f"waited {timeout_s:.0f} s for {what}"
        time.sleep(0.05)


def without_wall_time(table: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in table]


def run_log_times(out: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "cases").glob("*/run.log")}


# --- study files -------------------------------------------------------------------------------

FILE = f'[scenario]\nfile = "{BASIC}"\n\n[factors]\n'
"""A study of scenarios/paper/basic.xml: its factors follow on line 5."""
GENERATED = '[scenario]\ngenerator = "random"\nuavs = 3\n\n[factors]\n'
"""A study of a generated scenario: its factors follow on line 6."""


@pytest.mark.parametrize("text, line, words", [
    (FILE + "seed = [1, 2\n", 5, ("seed", "not valid TOML")),
    ("[run]\nuntil_s = 3 s\n", 2, ("until_s", "not valid TOML")),
    (FILE + "seed = [1]\nspeed = [5]\n", 6, ("[factors] speed", "unknown factor")),
    (FILE + "seed = []\n", 5, ("[factors] seed", "empty list")),
    (FILE + "seed = 1\n", 5, ("[factors] seed", "must be a list")),
    (FILE + "seed = [1, 1]\n", 5, ("[factors] seed", "repeats 1")),
    (FILE + "seed = [1]\ncruise_speed_mps = [5, 20]\n", 6, ("[factors] cruise_speed_mps = 20.0", "at most 15 m/s")),
    (FILE + "avoid = [\"tcas\", \"swerve\"]\n", 5, ('[factors] avoid = "swerve"', "unknown sense-and-avoid algorithm")),
    (FILE + "planner = [\"dijkstra\"]\n", 5, ("[factors] planner", "unknown path planner")),
    (FILE + "uavs = [2, 3]\n", 5, ("[factors] uavs", "not supported for a file scenario")),
    (FILE + "altitude_m = [30]\n", 5, ("[factors] altitude_m", "not supported for a file scenario")),
    (FILE + "control_period_s = [0.03]\n", 5, ("[factors] control_period_s = 0.03", "whole number of physics steps")),
    (FILE + "nmac_horizontal_m = [40]\n", 5, ("[factors] nmac_horizontal_m = 40.0", "NMAC volume")),
    (FILE + "fading = [\"rayleigh\"]\n", 5, ("[factors] fading", "unknown fading model")),
    (FILE + "latency_s = [-0.1]\n", 5, ("[factors] latency_s", "must be zero or more")),
    ('[scenario]\nfile = "gone.xml"\n', 2, ("[scenario] file", "no such file")),
    ('[scenario]\ngenerator = "grid"\n', 2, ('[scenario] generator = "grid"', "unknown generator")),
    ('[scenario]\ngenerator = "random"\n', 2, ("[scenario] generator", "needs uavs")),
    ('[scenario]\ngenerator = "random"\nuavs = 3\nheight_m = 5\n', 4, ("[scenario] height_m", "no such argument")),
    (GENERATED + "uavs = [2, 4]\n", 6, ("[factors] uavs", "[scenario] too (line 3)")),
    (GENERATED.replace("random", "paper3") + "altitude_m = [30]\n", 6, ("[factors] altitude_m", "no altitude_m")),
    (GENERATED + "altitude_m = [500]\n", 6, ("[factors] altitude_m = 500.0", "at most 120 m high")),
    (FILE + "seed = [1]\n\n[run]\nuntil_s = -1\n", 8, ("[run] until_s = -1", "must be positive")),
    (FILE + "seed = [1]\n\n[run]\nrealtime = true\n", 8, ("[run] realtime", "unknown key")),
    (FILE + "seed = [1]\n\n[metrics]\ncolumns = [\"collided\", \"smiles\"]\n", 8, ("[metrics] columns", "'smiles'")),
    (FILE + "seed = [1]\n\n[runs]\nuntil_s = 3\n", 7, ("[runs]", "unknown table")),
])
def test_a_bad_study_file_is_one_line_naming_its_file_line_and_key(tmp_path: Path, text: str, line: int,
                                                                   words: tuple[str, ...]) -> None:
    study = write(tmp_path, text)
    done = utsim(["study", "run", str(study), "--out", str(tmp_path / "out")], timeout_s=60)
    assert done.returncode == 2, done.stderr
    message = done.stderr.strip()
    assert "\n" not in message and message.startswith(f"utsim study: {study}:{line}: "), message
    assert all(word in message for word in words), message
    assert not (tmp_path / "out").exists()  # nothing is written before the whole study is checked


def test_a_scenario_file_that_does_not_load_is_named_by_its_own_line(tmp_path: Path) -> None:
    broken = write(tmp_path, BASIC.read_text().replace("<seed>1</seed>", "<seed>one</seed>"), "broken.xml")
    done = utsim(["study", "run", str(write(tmp_path, f'[scenario]\nfile = "{broken.name}"\n')), "--out",
                  str(tmp_path / "out")], timeout_s=60)
    assert done.returncode == 2 and done.stderr.strip().startswith(f"utsim study: {broken}:13: "), done.stderr


# --- factors -----------------------------------------------------------------------------------

def speeds(s: Scenario) -> list[float]:
    return [a.speed_mps for u in s.uavs for a in u.actions if isinstance(a, SetSpeed)]


@pytest.mark.parametrize("name, value, changed, holds", [
    ("seed", 7, {"seed"}, lambda s: s.seed == 7),
    ("avoid", "tcas", {"avoidance"}, lambda s: s.avoidance.name == "tcas"),
    ("avoid", "none", {"avoidance"}, lambda s: s.avoidance.name == "none"),
    ("planner", "astar", {"planner"}, lambda s: s.planner.name == "astar"),
    ("cruise_speed_mps", 7.5, {"uavs"}, lambda s: speeds(s) == [7.5, 7.5, 7.5]),
    ("control_period_s", 0.2, {"control_period_s"}, lambda s: s.control_period_s == pytest.approx(0.2)),
    ("sensing_range_m", 35.0, {"uavs", "uav_types"},
     lambda s: {u.type.sensing_range_m for u in s.uavs} == {t.sensing_range_m for t in s.uav_types} == {35.0}),
    ("fading", "logDistance", {"radio"}, lambda s: s.radio.fading == "logDistance"),
    ("path_loss_exponent", 3.5, {"radio"}, lambda s: s.radio.path_loss_exponent == 3.5),
    ("shadowing_db", 6.0, {"radio"}, lambda s: s.radio.shadowing_db == 6.0),
    ("decode_rate_per_s", 200.0, {"radio"}, lambda s: s.radio.decode_rate_per_s == 200.0),
    ("latency_s", 0.05, {"radio"}, lambda s: s.radio.latency_s == 0.05),
    ("separation_horizontal_m", 50.0, {"separation"}, lambda s: s.separation.horizontal_m == 50.0),
    ("separation_vertical_m", 10.0, {"separation"}, lambda s: s.separation.vertical_m == 10.0),
    ("nmac_horizontal_m", 5.0, {"separation"}, lambda s: s.separation.nmac_horizontal_m == 5.0),
    ("nmac_vertical_m", 3.0, {"separation"}, lambda s: s.separation.nmac_vertical_m == 3.0),
    ("lookahead_s", 30.0, {"separation"}, lambda s: s.separation.lookahead_s == 30.0),
])
def test_each_factor_changes_what_docs_studies_md_says_and_the_case_file_keeps_it(
        tmp_path: Path, name: str, value: object, changed: set[str], holds: Callable[[Scenario], bool]) -> None:
    study = read_study(write(tmp_path, FILE + f"{name} = [{toml_value(value)}]\n"))
    base = load(BASIC)
    scenario = build(study, [(name, study.factors[0].values[0])])
    assert {f for f in Scenario.__dataclass_fields__ if getattr(scenario, f) != getattr(base, f)} == changed
    assert holds(scenario)
    if "uavs" in changed:  # within a UAV: only the setSpeed commands, or only the type's sensing range
        for before, after in zip(base.uavs, scenario.uavs):
            assert replace(after, actions=before.actions, type=before.type) == before
            assert [a for a in after.actions if not isinstance(a, SetSpeed)] == \
                   [a for a in before.actions if not isinstance(a, SetSpeed)]
    assert loads(dumps(scenario)) == scenario  # the case's scenario.xml says the same to `utsim run`


def test_the_generator_factors_are_its_arguments(tmp_path: Path) -> None:
    study = read_study(write(tmp_path, '[scenario]\ngenerator = "random"\narea_m = 200\n\n'
                                       "[factors]\nuavs = [3, 5]\naltitude_m = [30, 60]\nseed = [4]\n"))
    scenario = build(study, [("uavs", 5), ("altitude_m", 30.0), ("seed", 4)])
    assert len(scenario.uavs) == 5 and {u.position[2] for u in scenario.uavs} == {30.0} and scenario.seed == 4
    from utsim.scenario.generate import random_scenario
    assert scenario == random_scenario(5, 200.0, 30.0, 4)
    assert plan(study).run_options(plan(study).cases[0]) == ["--seed", "4"]


def test_a_sweep_is_a_study_whose_study_toml_reads_back_as_it(tmp_path: Path) -> None:
    from cli.studies.study_file import to_toml
    from cli.sweep import SweepOptions, sweep_study

    for options in (SweepOptions(uavs=(2, 4), avoid=("none", "mvp"), seeds=2, area_m=50.0, until_s=12.0),
                    SweepOptions(uavs=(30,), preset="paper3", area_m=300.0)):
        study = sweep_study(options)
        again = read_study(write(tmp_path, to_toml(study)))
        assert [c.id for c in plan(again).cases] == [c.id for c in plan(study).cases]
        assert [dict(c.values) for c in plan(study).cases][-1] == {"uavs": options.uavs[-1],
                                                                  "avoid": options.avoid[-1], "seed": options.seeds}


# --- case ids ----------------------------------------------------------------------------------

def test_case_ids_are_stable_across_plans_and_differ_with_any_parameter(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    first = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2]"))))
    again = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2]"), "again.toml")))
    assert [c.id for c in first.cases] == [c.id for c in again.cases] and first.identity == again.identity
    assert len({c.id for c in first.cases}) == 4 and all(len(c.id) == 12 for c in first.cases)
    more = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2, 3]"), "more.toml")))
    assert {c.id for c in first.cases} < {c.id for c in more.cases}  # a case's id is its own parameters only
    assert more.identity != first.identity
    longer = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2]").replace("until_s = 3", "until_s = 4"),
                                   "longer.toml")))
    wider = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2]").replace("area_m = 60", "area_m = 70"),
                                  "wider.toml")))
    monkeypatch.setattr(cases, "code_version", lambda: {"utsim": "0.0.0", "sources_sha256": "another"})
    edited = plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2]"), "edited.toml")))
    for other in (longer, wider, edited):
        assert not {c.id for c in first.cases} & {c.id for c in other.cases}


# --- running ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small study run once, uninterrupted, on a terminal: its folder."""
    folder = tmp_path_factory.mktemp("reference")
    out = folder / "out"
    code, shown = on_a_terminal(["--log-level", "WARNING", "study", "run",
                                 str(write(folder, SMALL.format(seeds="[1, 2, 3]"))), "--out", str(out), "--jobs", "2"],
                                timeout_s=180)
    assert code == 0, shown
    progress = [part for part in shown.split("\r") if part.startswith("utsim study: ")]
    assert progress[0].startswith("utsim study: 0/6 cases done (0 failed)"), shown
    assert "6/6 cases done (0 failed), 0 running" in progress[-1] and " left" in progress[-1], shown
    return out


def test_a_study_runs_each_case_once_into_its_folder_and_summarises_the_seeds(reference: Path) -> None:
    table = rows(reference / "results.csv")
    assert [(r["avoid"], r["seed"]) for r in table] == [(a, s) for a in ("none", "mvp") for s in "123"]
    assert list(table[0])[:3] == ["case_id", "avoid", "seed"] and list(table[0])[-2:] == ["exit_code", "error"]
    for r in table:
        case = reference / "cases" / r["case_id"]
        assert r["exit_code"] == "0" and r["error"] == "" and float(r["sim_time_s"]) == 3.0
        assert (case / "run.mcap").is_file() and (case / "summary.json").is_file() and (case / "scenario.xml").is_file()
        assert int(r["total_messages"]) == int(r["sent_messages"]) + int(r["received_messages"]) > 0
    assert int(table[3]["advisories"]) > 0 == int(table[0]["advisories"])  # mvp advises in a 60 m square; none never
    summary = {(r["avoid"], r["metric"]): r for r in rows(reference / "summary.csv")}
    sent = [float(r["sent_messages"]) for r in table[:3]]
    mean = summary["none", "sent_messages"]
    assert int(mean["n"]) == 3 and float(mean["mean"]) == pytest.approx(sum(sent) / 3, abs=1e-6)
    assert float(mean["ci95_low"]) <= float(mean["mean"]) <= float(mean["ci95_high"])
    assert "seed" not in rows(reference / "summary.csv")[0]
    assert (reference / "study.toml").read_text() == SMALL.format(seeds="[1, 2, 3]")


def test_a_study_run_again_runs_nothing(reference: Path, no_orphans: list[str]) -> None:
    no_orphans.append(str(reference))
    before, table = run_log_times(reference), (reference / "results.csv").read_text()
    done = utsim(["study", "run", str(reference.parent / "study.toml"), "--out", str(reference)], timeout_s=60)
    assert done.returncode == 0, done.stderr
    assert "(0 run now, 6 finished before, 0 failed)" in done.stderr
    assert run_log_times(reference) == before and len(before) == 6
    assert (reference / "results.csv").read_text() == table


class _OneRowThenWait:
    """A CaseRunner whose first case ends at once and whose others never do."""

    def __init__(self) -> None:
        self.cases: list[cases.Case] = []
        self.stopped = self.closed = False

    def describe(self) -> str:
        return "in this test"

    def start(self, plan: cases.Plan, folder: object, to_run: Sequence[cases.Case], run_id_stem: str) -> None:
        self.cases = list(to_run)

    def finished(self, timeout_s: float) -> list[dict[str, object]]:
        if len(self.cases) == 6:
            return [{"case_id": self.cases.pop(0).id, "sent_messages": 12, "exit_code": 0, "error": ""}]
        time.sleep(min(timeout_s, 0.05))
        return []

    @property
    def pending(self) -> int:
        return len(self.cases)

    def running(self) -> str:
        return f"{len(self.cases)} running"

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        self.closed = True


def test_an_interrupt_while_the_tables_are_written_lets_them_be_written(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """SIGINT arriving in the middle of writing summary.csv (say, while scipy.stats is imported for the first
    time) stops the study after the write, not inside it."""
    from cli.studies import running

    def summarise_interrupted(rows: list[dict[str, object]], *args: object) -> object:
        if rows:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # the handler runs here, inside the write
        return summarise(rows, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(running, "summarise", summarise_interrupted)
    runner = _OneRowThenWait()
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        running.run_cases(plan(read_study(write(tmp_path, SMALL.format(seeds="[1, 2, 3]")))), out, runner)
    assert runner.stopped and runner.closed
    assert [r["sent_messages"] for r in rows(out / "results.csv")] == ["12"]
    written = {r["metric"]: r for r in rows(out / "summary.csv")}
    assert written["sent_messages"]["n"] == "1" and float(written["sent_messages"]["mean"]) == 12


def test_an_interrupted_study_resumes_to_the_results_of_an_uninterrupted_one(reference: Path, tmp_path: Path,
                                                                             no_orphans: list[str]) -> None:
    out = tmp_path / "out"
    no_orphans.append(str(out))
    study = write(tmp_path, SMALL.format(seeds="[1, 2, 3]"))
    proc = start(["--log-level", "WARNING", "study", "run", str(study), "--out", str(out), "--jobs", "2"],
                 tmp_path / "study.log")
    try:
        wait_for("two rows in results.csv, or the study's end", lambda: proc.poll() is not None or (
            (out / "results.csv").is_file() and len(rows(out / "results.csv")) >= 2))
        assert proc.poll() is None, (tmp_path / "study.log").read_text()
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C at a terminal: to the study's group, not its runs'
        assert proc.wait(60) == 130, (tmp_path / "study.log").read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    kept = rows(out / "results.csv")
    assert 2 <= len(kept) < 6 and all(r["exit_code"] == "0" for r in kept)
    finished = {r["case_id"]: (out / "cases" / r["case_id"] / "run.log").stat().st_mtime_ns for r in kept}
    done = utsim(["study", "run", str(study), "--out", str(out), "--jobs", "2"], timeout_s=180)
    assert done.returncode == 0, done.stderr
    assert f"({6 - len(kept)} run now, {len(kept)} finished before, 0 failed)" in done.stderr
    assert {k: v for k, v in run_log_times(out).items() if k in finished} == finished  # none of them ran again
    assert without_wall_time(rows(out / "results.csv")) == without_wall_time(rows(reference / "results.csv"))


BROKEN_PLUGIN = "raise RuntimeError('this plug-in is broken on purpose')\n"


def test_a_failed_case_is_a_row_and_another_study_needs_force(tmp_path: Path, no_orphans: list[str]) -> None:
    out = tmp_path / "out"
    no_orphans.append(str(out))
    write(tmp_path, BROKEN_PLUGIN, "broken.py")
    write(tmp_path, BASIC.read_text().replace("<seed>1</seed>", '<seed>1</seed>\n<avoidance file="broken.py" '
                                                                'class="Broken"/>'), "broken.xml")
    study = write(tmp_path, '[scenario]\nfile = "broken.xml"\n\n[factors]\nseed = [1, 2]\n\n[run]\nuntil_s = 2\n')
    done = utsim(["study", "run", str(study), "--out", str(out)], timeout_s=120)
    assert done.returncode == 1 and "(2 run now, 0 finished before, 2 failed)" in done.stderr, done.stderr
    table = rows(out / "results.csv")
    assert [r["seed"] for r in table] == ["1", "2"]
    for r in table:
        assert r["exit_code"] == "2" and "broken on purpose" in r["error"] and r["collided"] == "", r
    assert {r["n"] for r in rows(out / "summary.csv")} == {"0"}  # a failed case gives no value
    again = utsim(["study", "run", str(study), "--out", str(out)], timeout_s=120)
    assert "(2 run now, 0 finished before, 2 failed)" in again.stderr, again.stderr  # failed cases run again

    other = write(tmp_path, study.read_text().replace("[1, 2]", "[1, 2, 3]"), "other.toml")
    refused = utsim(["study", "run", str(other), "--out", str(out)], timeout_s=60)
    assert refused.returncode == 2, refused.stderr
    assert "\n" not in refused.stderr.strip() and "holds another study" in refused.stderr and "--force" in refused.stderr
    forced = utsim(["study", "run", str(other), "--out", str(out), "--force"], timeout_s=120)
    assert "(3 run now, 0 finished before, 3 failed)" in forced.stderr, forced.stderr
    assert {p.name for p in (out / "cases").iterdir()} == {r["case_id"] for r in rows(out / "results.csv")}
    assert len(rows(out / "results.csv")) == 3 and (out / "study.toml").read_text() == other.read_text()


# --- statistics ---------------------------------------------------------------------------------

def test_the_confidence_interval_of_a_known_sample_is_students_t_in_closed_form() -> None:
    estimate = t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # t_{0.975, 4}; s^2 = 10 / 4
    assert estimate.n == 5 and estimate.mean == 3.0 and estimate.sd == pytest.approx(math.sqrt(2.5), rel=1e-12)
    assert estimate.half_width == pytest.approx(half, rel=1e-9) == pytest.approx(1.9632, abs=1e-4)
    assert (estimate.low, estimate.high) == (pytest.approx(3 - half), pytest.approx(3 + half))
    one = t_interval([4.0])
    assert (one.n, one.mean, one.sd, one.low, one.high) == (1, 4.0, None, None, None)
    assert t_interval([]).mean is None


def test_the_summary_groups_the_seeds_of_each_combination_and_leaves_failed_cases_out() -> None:
    table = [{"uavs": 10, "seed": s, "collided": c, "exit_code": 0, "error": ""} for s, c in ((1, 1), (2, 2), (3, 3))]
    table += [{"uavs": 20, "seed": 1, "collided": 5, "exit_code": 0, "error": ""},
              {"uavs": 20, "seed": 2, "collided": "", "exit_code": 1, "error": "world exited with code 1"}]
    summary = summarise(table, ["uavs", "seed"], ["collided"])
    assert [(r["uavs"], r["n"], r["mean"]) for r in summary] == [(10, 3, 2.0), (20, 1, 5.0)]
    assert summary[0]["ci95_high"] == pytest.approx(2 + 4.302652729911275 / math.sqrt(3), abs=1e-6)
    assert summary[1]["ci95_low"] is None and summary[1]["sd"] is None
