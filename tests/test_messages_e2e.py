"""Requests, acknowledgements, emergencies, advisories and status changes across processes, from the recording.

scenarios/messages/stations.xml, run with two agent hosts (the ground station and the satellite run on
the first, drone 2 flies on the second), then read back through `utsim logs`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import ROOT, rid, utsim

from utsim.messages import MessageKind
from utsim.recording import decoded

STATIONS = ROOT / "scenarios" / "messages" / "stations.xml"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("stations")
    result = utsim(["run", str(STATIONS), "--out", str(out), "--agent-hosts", "2", "--run-id", rid("messages")])
    assert result.returncode == 0, result.stderr
    result = utsim(["logs", str(out / "run.mcap"), "--out", str(out / "logs")])
    assert result.returncode == 0, result.stderr
    return out


def table(run: Path, name: str) -> list[dict[str, str]]:
    with open(run / "logs" / f"{name}.csv", newline="") as stream:
        return list(csv.DictReader(stream))


def altitude(run: Path, uav: int, after_s: float) -> np.ndarray:
    return np.array([f.position[int(np.flatnonzero(f.ids == uav)[0]), 2]
                     for t, f in decoded(run / "run.mcap", "StateFrame") if t >= after_s * 1e9])


def transmissions(run: Path) -> list:
    return [m for _, step in decoded(run / "run.mcap", "AgentStep") for m in step.transmissions]


def test_an_accepted_request_is_acknowledged_once_and_done(run: Path) -> None:
    rows = [r for r in table(run, "ground_stations") if r["event"] == "request" and r["other"] == "drone 3"]
    assert [r["detail"] for r in rows] == ["setAltitude 40: sent (attempt 1)",
                                           "setAltitude 40: accepted after 1 attempt(s)"]
    acks = [m for m in transmissions(run) if m.kind == MessageKind.MESSAGE_ACK and m.sender == 3]
    assert len(acks) == 1 and acks[0].accepted and acks[0].receiver == 6  # the ground station follows the 5 UAVs
    assert altitude(run, 3, 0.0)[:60].max() < 21.0  # cruising at 20 m for 6 s, before the request at t = 8 s
    assert 39.0 < altitude(run, 3, 8.0).max() < 41.0


def test_a_request_beyond_the_uav_type_is_refused_with_the_reason(run: Path) -> None:
    acks = [m for m in transmissions(run) if m.kind == MessageKind.MESSAGE_ACK and m.sender == 2]
    assert len(acks) == 1 and not acks[0].accepted and "120 m" in acks[0].text
    assert altitude(run, 2, 9.0).max() < 21.0
    drone2 = table(run, "uav/drone 2")
    assert any(r["event"] == "command" and r["other"] == "control" and "refused" in r["detail"] for r in drone2)


def test_an_unanswered_request_is_retried_then_given_up(run: Path) -> None:
    sent = [m for m in transmissions(run) if m.kind == MessageKind.MESSAGE_REQUEST and m.receiver == 5]
    assert [m.attempt for m in sent] == [1, 2, 3]  # requestRetries = 2
    assert len({m.request_id for m in sent}) == 1 and sent[0].request_id == sent[0].msg_id
    assert [round(m.sim_time_ns / 1e9, 2) for m in sent] == [10.0, 11.0, 12.0]  # requestTimeout = 1 s
    rows = [r["detail"] for r in table(run, "ground_stations") if r["event"] == "request" and r["other"] == "drone 5"]
    assert rows[-1] == "setSpeed 3: unanswered after 3 attempt(s), given up"
    ids = {str(m.msg_id) for m in sent}
    outcomes = [(r["receiver"], r["outcome"]) for r in table(run, "communication") if r["msg_id"] in ids]
    assert outcomes == [("drone 5", "out_of_range")] * 3  # a unicast is missed by its addressee only


def test_a_malfunction_raises_an_emergency_the_satellite_relays_and_the_uav_lands(run: Path) -> None:
    emergencies = [m for m in transmissions(run) if m.kind == MessageKind.MESSAGE_EMERGENCY]
    assert [(m.sender, m.receiver) for m in emergencies] == [(4, 0), (7, 6)]  # drone 4 broadcasts, sat 1 relays
    assert round(emergencies[0].sim_time_ns / 1e9, 2) == 12.0 and "motor failure" in emergencies[0].text
    seen = [r for r in table(run, "ground_stations") if r["event"] == "emergency"]
    assert [r["other"] for r in seen] == ["drone 4", "sat 1"]
    assert altitude(run, 4, 40.0).max() < 0.5
    *_, (_, last) = decoded(run / "run.mcap", "StateFrame")
    assert abs(last.position[3, 1] + 60.0) > 10.0, "drone 4 landed where it failed, not at its target"


def test_the_satellite_advisory_reaches_every_uav_in_its_footprint(run: Path) -> None:
    for n in range(1, 6):
        rows = table(run, f"uav/drone {n}")
        assert any(r["event"] == "received" and r["other"] == "sat 1" and "wind rising" in r["detail"] for r in rows)


def test_status_messages_report_changes_and_not_a_steady_hover(run: Path) -> None:
    status = [m for m in transmissions(run) if m.kind == MessageKind.MESSAGE_STATUS and m.sender == 1]
    reasons = {r for m in status for r in m.text.split(",")}
    assert {"altitude", "direction"} <= reasons
    hover = [f.velocity[0] for t, f in decoded(run / "run.mcap", "StateFrame") if 20e9 < t < 27e9]
    assert np.abs(np.array(hover)).max() < 0.5  # drone 1 holds here, during its `wait 10`
    assert [m for m in status if 20.0 < m.sim_time_ns / 1e9 < 27.0] == []


def test_the_second_scenarios_periodic_messages_rise_hold_at_ten_and_fall(tmp_path: Path) -> None:
    """The paper's Figure 10, from a run of scenarios/paper/periodic.xml (at a 0.1 s physics step and a 0.2 s
    control period, to be quick: the periodic messages every 10 s follow either)."""
    source = (ROOT / "scenarios" / "paper" / "periodic.xml").read_text()
    assert "<physicsStep>0.02</physicsStep>" in source
    scenario = tmp_path / "periodic.xml"
    scenario.write_text(source.replace("<physicsStep>0.02</physicsStep>", "<physicsStep>0.1</physicsStep>"))
    result = utsim(["run", str(scenario), "--out", str(tmp_path / "run"), "--run-id", rid("figure10"),
                    "--control-period", "0.2"], timeout_s=400)
    assert result.returncode == 0, result.stderr
    times = np.array([m.sim_time_ns / 1e9 for m in transmissions(tmp_path / "run")
                      if m.kind == MessageKind.MESSAGE_PERIODIC])
    per_10_s = np.bincount((times // 10).astype(int)).tolist()
    top = per_10_s.index(10)
    rising, holding = per_10_s[:top + 1], per_10_s[top:]
    last_ten = top + holding.index(next(c for c in holding if c < 10)) - 1
    falling = per_10_s[last_ten:]
    assert rising == sorted(rising) and rising[1] == 1 and 120 <= 10 * top <= 140  # one UAV more every ~13 s
    assert set(per_10_s[top:last_ten + 1]) == {10} and 10 * last_ten >= 540  # all ten flying
    assert falling == sorted(falling, reverse=True) and falling[-1] == 1 and 1080 <= 10 * len(per_10_s) <= 1110


def test_a_healthy_run_loses_no_message_and_counts_those_sent_in_its_last_tick(tmp_path: Path) -> None:
    # ended at 30 s, a whole second: on a periodic broadcast (every 1 s), which no medium tick follows
    result = utsim(["run", str(STATIONS), "--out", str(tmp_path), "--until", "30", "--run-id", rid("at-end")])
    assert result.returncode == 0, result.stderr
    messages = json.loads((tmp_path / "summary.json").read_text())["messages"]
    steps = [step for _, step in decoded(tmp_path / "run.mcap", "AgentStep")]
    last = max(step.tick for step in steps)
    at_end = sum(int((step.transmissions.tick == last).sum()) for step in steps)
    assert at_end > 0
    assert messages["lost"] == 0 and messages["sent_at_end"] == at_end
