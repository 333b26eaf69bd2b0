"""The recording tools on one real run of the paper's first scenario: visual layer, recover, logs, report, replay."""

from __future__ import annotations

import csv
import json
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf.GeoJSON_pb2 import GeoJSON
from helpers.commands import BASIC, chunks_at_level, rid, utsim
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from cli.run import RunOptions, run
from readers import logs
from readers.replay import ReplayConfig, describe, replay
from readers.report import SWEEP_COLUMNS, report
from recorder.mcap_file import McapRecording, RecordingError
from recorder.service import RecorderConfig
from recorder.service import main as recorder_main
from utsim.errors import RunError
from utsim.foxglove import UAV_GEOJSON, UAV_POINTS, VisualLayer, to_geodetic
from utsim.keys import Keys
from utsim.messages import (
    AIRBORNE,
    COLLIDED,
    POWERED,
    Event,
    EventBatch,
    EventKind,
    LinkOutcome,
    MediumStep,
    StateFrame,
)
from utsim.recording import is_complete, iter_raw, read_attachments, read_metadata
from utsim.scenario import GeoOrigin
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session, read_sim_time

PERIOD_S = 5.0
STEP_NS = 20_000_000


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("basic")
    done = utsim(["run", str(BASIC), "--out", str(out), "--run-id", rid("tools-basic")])
    assert done.returncode == 0, done.stderr
    return out


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def frame(n: int, tick: int = 0) -> StateFrame:
    rng = np.random.default_rng(tick)
    status = np.full(n, AIRBORNE, np.uint32)
    status[::7] |= COLLIDED
    return StateFrame(tick=tick, sim_time_ns=tick * STEP_NS, step_ns=STEP_NS, lockstep=True, answered=(),
                      ids=np.arange(1, n + 1, dtype=np.uint32),
                      position=rng.uniform(-500, 500, (n, 3)).astype(np.float32),
                      velocity=np.zeros((n, 3), np.float32), status=status, battery=np.ones(n, np.float32))


# --- the visual layer -------------------------------------------------------------------

def test_a_run_opens_in_foxglove_with_a_scene_and_map_topics(run_dir: Path) -> None:
    with open(run_dir / "run.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        by_topic: dict[str, list] = defaultdict(list)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic.startswith("/foxglove/"):
                by_topic[channel.topic].append((message.log_time, schema.name, decoded))
    assert {t: v[0][1] for t, v in by_topic.items()} == {
        "/foxglove/scene/static": "foxglove.SceneUpdate", "/foxglove/map/objects": "foxglove.GeoJSON",
        "/foxglove/scene/uavs": "foxglove.SceneUpdate", "/foxglove/uavs/drone_1/fix": "foxglove.LocationFix",
        "/foxglove/uavs/drone_2/fix": "foxglove.LocationFix", "/foxglove/uavs/drone_3/fix": "foxglove.LocationFix"}
    static = by_topic["/foxglove/scene/static"][0][2]
    assert sorted(e.id for e in static.entities) == ["object/Passive Object 1", "object/Passive Object 2"]
    assert all(len(e.cubes) == 1 for e in static.entities)
    scenes = by_topic["/foxglove/scene/uavs"]
    sim_s = json.loads((run_dir / "summary.json").read_text())["sim_time_s"]
    assert abs(len(scenes) - sim_s * 5) <= 2  # 5 Hz of sim time
    last = scenes[-1][2]
    assert sorted(e.id for e in last.entities) == ["uav/drone 1", "uav/drone 2", "uav/drone 3"]
    assert all(len(e.spheres) == 1 and len(e.lines) == 1 and len(e.lines[0].points) > 10 for e in last.entities)
    fix = by_topic["/foxglove/uavs/drone_1/fix"][-1][2]
    origin = GeoOrigin()
    assert abs(fix.latitude - origin.lat_deg) < 0.01 and abs(fix.longitude - origin.lon_deg) < 0.01
    assert fix.altitude > origin.alt_m


def test_local_tangent_plane_conversion() -> None:
    origin = GeoOrigin(lat_deg=45.0, lon_deg=7.0, alt_m=100.0)
    geo = to_geodetic(origin, np.array([[0.0, 0.0, 0.0], [0.0, 1000.0, 10.0], [1000.0, 0.0, 0.0]]))
    assert geo[0] == pytest.approx([45.0, 7.0, 100.0], abs=1e-6)
    assert geo[1, 0] - 45.0 == pytest.approx(1000 / 111_132, rel=1e-3)   # a degree of latitude at 45 deg
    assert geo[2, 1] - 7.0 == pytest.approx(1000 / 78_847, rel=1e-3)     # a degree of longitude at 45 deg
    assert geo[1, 2] == pytest.approx(110.0, abs=0.2)


def test_the_visual_layer_at_10000_uavs_is_one_cloud_down_sampled() -> None:
    layer = VisualLayer(None)
    frames = [frame(10_000, tick) for tick in range(0, 60)]
    out = [m for f in frames for m in layer.on_frame(f.sim_time_ns, f)]
    topics = [m.topic for m in out]
    assert topics.count(UAV_POINTS) == 6          # 60 ticks of 20 ms = 1.2 s at 5 Hz
    assert topics.count(UAV_GEOJSON) == 2         # 1 Hz
    assert not [t for t in topics if t.endswith("/fix")]  # no per-UAV topics above 200 UAVs
    geojson = json.loads(GeoJSON.FromString(next(m for m in out if m.topic == UAV_GEOJSON).data).geojson)
    assert sum(f["properties"]["count"] for f in geojson["features"]) == 10_000


# --- recover -----------------------------------------------------------------------------

def test_recover_rewrites_a_cut_recording_into_a_complete_one(tmp_path: Path) -> None:
    """At the level the recorder wrote, which its metadata says."""
    broken = tmp_path / "broken.mcap"
    keys = Keys("cut")
    recording = McapRecording.create(broken, chunk_size=2048, zstd_level=9)
    recording.add_metadata("utsim", {"run_id": "cut", "zstd_level": "9"})
    recording.add_attachment("basic.xml", "application/xml", BASIC.read_bytes())
    for tick in range(300):
        recording.write(keys.state, "utsim.v1.StateFrame", tick * STEP_NS, 7 + tick, frame(3, tick).encode())
    # never finished: what a SIGKILLed recorder leaves
    with open(broken, "rb") as stream:
        assert not is_complete(stream)
    readable = [(m.log_time, m.publish_time, bytes(m.data)) for _, _, m in iter_raw(broken)]
    assert 0 < len(readable) < 300

    fixed = tmp_path / "fixed.mcap"
    done = utsim(["recover", str(broken), "--out", str(fixed)])
    assert done.returncode == 0, done.stderr
    with open(fixed, "rb") as stream:
        assert is_complete(stream)
        summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics.message_count == len(readable)
        assert summary.chunk_indexes
    assert [(m.log_time, m.publish_time, bytes(m.data)) for _, _, m in iter_raw(fixed)] == readable
    meta = read_metadata(fixed)
    assert meta["utsim"] == {"run_id": "cut", "zstd_level": "9"}
    assert meta["utsim.recover"]["messages"] == str(len(readable))
    assert [a.name for a in read_attachments(fixed)] == ["basic.xml"]
    assert chunks_at_level(fixed.read_bytes(), 9) and not chunks_at_level(fixed.read_bytes(), 1)
    recording.finish()


def test_a_recording_at_a_level_zstd_has_not_is_refused_before_its_file_exists(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="zstd level 23"):
        McapRecording.create(tmp_path / "never.mcap", zstd_level=23)
    assert not (tmp_path / "never.mcap").exists()
    with pytest.raises(RunError, match="zstd level 0"):
        run(RunOptions(scenario=str(BASIC), out_dir=str(tmp_path / "out"), zstd_level=0))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["recover", "{bad}", "--out", "{out}"], ["logs", "{bad}", "--out", "{out}"],
                                     ["replay", "{bad}"], ["report", "{bad}", "--out", "{out}"]])
def test_a_file_that_is_not_mcap_gives_one_clear_error(tmp_path: Path, command: list[str]) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"<ArrayOfObjectState/>")
    out = tmp_path / "out"
    done = utsim([c.format(bad=bad, out=out) for c in command], timeout_s=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert f"utsim {command[0]}: not an MCAP recording" in done.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("command", ["logs", "report"])
def test_out_naming_a_file_is_one_clear_error_and_the_file_is_kept(run_dir: Path, tmp_path: Path,
                                                                   command: str) -> None:
    taken = tmp_path / "notes.txt"
    taken.write_text("mine\n")
    for out in (taken, taken / "inside"):
        done = utsim([command, str(run_dir / "run.mcap"), "--out", str(out)], timeout_s=120)
        assert done.returncode == 2 and "Traceback" not in done.stderr
        assert done.stderr.strip().splitlines()[-1].startswith(f"utsim {command}: --out {out}: {taken} is a file")
    assert taken.read_text() == "mine\n"


# --- logs --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def logs_dir(run_dir: Path) -> Path:
    out = run_dir / "utsim-logs"
    done = utsim(["logs", str(run_dir / "run.mcap"), "--out", str(out)])
    assert done.returncode == 0, done.stderr
    return out


def test_logs_of_the_first_scenario(run_dir: Path, logs_dir: Path) -> None:
    messages = read_csv(logs_dir / "messages.csv")
    assert list(messages[0]) == ["time_s", "msg_id", "type", "sender", "priority", "delivered", "faded", "congested",
                                 "beyond_reach"]
    sim_s = json.loads((run_dir / "summary.json").read_text())["sim_time_s"]
    expected_times = [PERIOD_S * k for k in range(1, int(sim_s // PERIOD_S) + 1)]
    for uav in ("drone 1", "drone 2", "drone 3"):
        sent = [m for m in messages if m["sender"] == uav]
        mine = [m for m in sent if m["type"] == "periodic"]
        assert [float(m["time_s"]) for m in mine] == expected_times   # a periodic message every 5 s
        assert {m["type"] for m in sent} == {"periodic", "status"}
        # two other UAVs, reached or beyond reach: the first scenario's disk medium neither fades nor congests
        assert all((int(m["faded"]), int(m["congested"])) == (0, 0) for m in sent)
        assert all(int(m["delivered"]) + int(m["beyond_reach"]) == 2 for m in sent)
    summary = json.loads((run_dir / "summary.json").read_text())["messages"]
    assert sum(int(m["delivered"]) for m in messages) == summary["delivered"]
    assert sum(int(m["beyond_reach"]) for m in messages) == summary["beyond_reach"]

    communication = read_csv(logs_dir / "communication.csv")
    by_msg: dict[str, list[str]] = defaultdict(list)
    for row in communication:
        by_msg[row["msg_id"]].append(row["outcome"])
    for m in messages:
        outcomes = by_msg[m["msg_id"]]
        assert outcomes.count("delivered") == int(m["delivered"])
        # misses within range get a row each; the broadcast's receivers beyond range get none
        assert len(outcomes) - outcomes.count("delivered") <= int(m["beyond_reach"])
        assert "out_of_range" not in outcomes
    assert set(r["outcome"] for r in communication) <= {"delivered", "out_of_range", "lost"}

    active = read_csv(logs_dir / "active_uavs.csv")
    frames = sum(1 for _, c, _ in iter_raw(run_dir / "run.mcap") if c.topic.endswith("/world/state"))
    assert len(active) == frames and {r["active"] for r in active} == {"3"}
    assert list(active[0]) == ["time_s", "active", "airborne", "on_ground", "powered", "collided", "lost"]
    assert {r["collided"] for r in active} == {r["lost"] for r in active} == {"0"}
    assert {r["airborne"] for r in active[-5:]} == {"3"}  # hovering at their last targets
    assert [float(r["time_s"]) for r in active[:3]] == [0.0, 0.1, 0.2]  # one row per frame: the control period
    assert read_csv(logs_dir / "collisions.csv") == []
    assert (logs_dir / "collisions.csv").read_text().strip() == "time_s,uav,other,speed_mps"
    assert (logs_dir / "satellite.csv").read_text().strip() == "time_s,satellite,event,other,detail"
    assert (logs_dir / "ground_stations.csv").read_text().strip() == "time_s,station,event,other,detail"

    uav1 = read_csv(logs_dir / "uav" / "drone 1.csv")
    sent = [r for r in uav1 if r["event"] == "sent"]
    assert [float(r["time_s"]) for r in sent if r["detail"].startswith("periodic")] == expected_times
    assert all(r["detail"].startswith(("periodic", "status")) for r in sent)
    received = [r for r in uav1 if r["event"] == "received"]
    assert received and all(r["detail"].startswith(("periodic", "status")) for r in received)
    assert len(received) == sum(1 for c in communication if c["receiver"] == "drone 1" and c["outcome"] == "delivered")
    assert [r["event"] for r in uav1][-1] == "plan_done"
    jsonl = [json.loads(line) for line in (logs_dir / "uav" / "drone 1.jsonl").read_text().splitlines()]
    assert [str(r["time_s"]) for r in jsonl] == [r["time_s"] for r in uav1]


# --- report ------------------------------------------------------------------------------

def test_report_of_a_run_plots_the_logs(run_dir: Path, logs_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    figures = report(run_dir, out)
    for name in ("timeline_drone_1.png", "periodic.png", "active.png", "trajectories.png"):
        assert (out / name).stat().st_size > 5000
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "index.html").read_text()
    assert all(f'src="{name}"' in page for name in figures) and "sim_time_s" in page

    messages = read_csv(logs_dir / "messages.csv")
    periodic = figures["periodic.png"]
    per_bin = defaultdict(int)
    for m in messages:
        if m["type"] == "periodic":
            per_bin[int(float(m["time_s"]) // PERIOD_S)] += 1
    assert periodic["count"] == [per_bin.get(k, 0) for k in range(len(periodic["count"]))]
    assert periodic["start_s"][:3] == [0.0, 5.0, 10.0]

    timeline = figures["timeline_drone_1.png"]
    uav1 = read_csv(logs_dir / "uav" / "drone 1.csv")
    assert timeline == {e: [float(r["time_s"]) for r in uav1 if r["event"] == e] for e in {r["event"] for r in uav1}}
    active = read_csv(logs_dir / "active_uavs.csv")
    assert figures["active.png"]["active"] == [int(r["active"]) for r in active]
    final = json.loads((run_dir / "summary.json").read_text())["final_positions"]
    track = figures["trajectories.png"]["drone 1"]
    assert np.allclose(track[-1], final["1"][:2], atol=1.0)


def test_report_of_a_sweep_plots_its_columns(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.csv"
    rows = [(20, 2, 10.0, 40, 60), (40, 9, 22.5, 80, 200), (80, 30, 37.5, 160, 900)]
    sweep.write_text(",".join(SWEEP_COLUMNS) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows[::-1]))
    out = tmp_path / "sweep-report"
    done = utsim(["report", str(sweep), "--out", str(out)], timeout_s=60)
    assert done.returncode == 0, done.stderr
    assert all((out / f).stat().st_size > 5000 for f in ("collided.png", "percent_collided.png", "messages.png"))
    figures = report(sweep, tmp_path / "again")
    assert figures["collided.png"] == {"runs": {"uavs": [20, 40, 80], "collided": [2, 9, 30]}}  # no paper points
    assert figures["percent_collided.png"]["runs"]["percent_collided"] == [10.0, 22.5, 37.5]
    assert figures["messages.png"] == {"runs": {"uavs": [20, 40, 80], "periodic_messages": [40, 80, 160],
                                                "total_messages": [60, 200, 900]}}
    broken = tmp_path / "broken.csv"
    broken.write_text("uavs,collided\n1,2\n")
    done = utsim(["report", str(broken), "--out", str(out)], timeout_s=60)
    assert done.returncode == 2 and "lacks column(s) percent_collided" in done.stderr


def test_report_of_a_paper3_sweep_marks_the_papers_points_and_tables_the_means(tmp_path: Path) -> None:
    from cli.sweep import COLUMNS

    rows = [{"uavs": n, "avoid": avoid, "seed": seed, "collided": c, "percent_collided": 100 * c / n,
             "periodic_messages": 10 * n, "sent_messages": 11 * n, "received_messages": n * n,
             "total_messages": 11 * n + n * n, "preset": "paper3", "area_m": 1000.0, "uav_size_m": 2.88}
            for n, avoid, seed, c in ((200, "none", 1, 96), (200, "none", 2, 104), (750, "none", 1, 580),
                                      (750, "none", 2, 590), (200, "mvp", 1, 10), (750, "mvp", 1, 40))]
    sweep = tmp_path / "sweep.csv"
    with open(sweep, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    figures = report(sweep, tmp_path / "report")
    assert figures["collided.png"]["none"] == {"uavs": [200, 750], "collided": [100.0, 585.0]}
    assert figures["collided.png"]["mvp"]["collided"] == [10.0, 40.0]
    assert figures["collided.png"]["paper"] == {"uavs": [200, 750], "collided": [100.0, 585.0]}
    assert figures["percent_collided.png"]["paper"]["percent_collided"] == [50.0, 78.0]
    assert figures["messages.png"]["none"]["total_messages"] == [11 * 200 + 200 ** 2, 11 * 750 + 750 ** 2]
    with open(tmp_path / "report" / "table.csv", newline="") as stream:
        table = {(r["avoid"], int(r["uavs"])): r for r in csv.DictReader(stream)}
    assert float(table["none", 750]["collided"]) == 585 and table["none", 750]["collided_range"] == "580-590"
    assert int(table["none", 200]["runs"]) == 2 and float(table["none", 200]["paper_percent_collided"]) == 50
    assert float(table["mvp", 200]["received_messages"]) == 200 ** 2
    page = (tmp_path / "report" / "index.html").read_text()
    assert "<th>collided_range</th>" in page and "<td>580-590</td>" in page
    assert "<th>received_messages grow as N^ (none)</th><td>2.0</td>" in page  # n * n receptions
    assert "<th>periodic_messages grow as N^ (none)</th><td>1.0</td>" in page
    # the paper's points belong to its 1 km square only
    with open(sweep, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows([{**r, "area_m": 500.0} for r in rows])
    assert "paper" not in report(sweep, tmp_path / "small")["collided.png"]


# --- replay ------------------------------------------------------------------------------

SIMULATION = ("world/state", "world/events", "world/end", "agents/", "medium/")


def simulation_payloads(path: Path, run_id: str) -> dict[str, list[tuple[int, bytes]]]:
    prefix = f"utsim/{run_id}/"
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    for _, channel, message in iter_raw(path, log_time_order=False):
        relative = channel.topic.removeprefix(prefix)
        if channel.topic.startswith(prefix) and relative.startswith(SIMULATION):
            out[relative].append((message.log_time, bytes(message.data)))
    return dict(out)


class RecorderThread:
    def __init__(self, run_id: str, out: Path, endpoint: str) -> None:
        self.stop = threading.Event()
        self.code: list[int] = []
        config = RecorderConfig(run_id=run_id, out_path=str(out), end_timeout_s=10.0)
        self.thread = threading.Thread(
            target=lambda: self.code.append(recorder_main(config, ZenohOptions(connect=(endpoint,)), stop=self.stop)))
        self.thread.start()

    def join(self, timeout_s: float) -> None:
        self.thread.join(timeout_s)
        if self.thread.is_alive():
            self.stop.set()
            self.thread.join(timeout_s)


def test_a_replayed_run_recorded_again_has_the_same_payloads(run_dir: Path, tmp_path: Path) -> None:
    endpoint = loopback_endpoint(free_port())
    again = tmp_path / "again.mcap"
    recorder = RecorderThread(rid("tools-replayed"), again, endpoint)
    try:
        started = time.monotonic()
        stats = replay(ReplayConfig(path=str(run_dir / "run.mcap"), speed=20.0, run_id=rid("tools-replayed"),
                                    expect_recorders=1, start_timeout_s=20.0), ZenohOptions(listen=(endpoint,)))
        elapsed = time.monotonic() - started
    finally:
        recorder.join(20.0)
    assert recorder.code == [0]
    original = simulation_payloads(run_dir / "run.mcap", rid("tools-basic"))
    assert simulation_payloads(again, rid("tools-replayed")) == original
    assert stats.published == sum(len(v) for v in original.values())
    sim_s = json.loads((run_dir / "summary.json").read_text())["sim_time_s"]
    assert sim_s / 20 * 0.5 < elapsed < sim_s / 20 + 30  # the recorded timing at x20 (a slow start-up allowed)
    assert read_metadata(again)["utsim"]["run_id"] == rid("tools-replayed")
    assert [a.data for a in read_attachments(again)] == [a.data for a in read_attachments(run_dir / "run.mcap")]


def test_replay_keeps_the_recorded_timing_scaled_by_speed(run_dir: Path) -> None:
    """Judged on the frames as they arrive (sim time against wall time), so start-up does not count."""
    endpoint = loopback_endpoint(free_port())
    run_id = rid("tools-timing")
    arrivals: list[tuple[float, int]] = []
    session = open_session(ZenohOptions(listen=(endpoint,)))
    frames = session.declare_subscriber(Keys(run_id).state,
                                        lambda sample: arrivals.append((time.monotonic(), read_sim_time(sample) or 0)))
    try:
        done = utsim(["replay", str(run_dir / "run.mcap"), "--speed", "5", "--start", "1", "--end", "4",
                      "--topics", "world/*", "--run-id", run_id, "--connect", endpoint], timeout_s=60)
    finally:
        frames.undeclare()
        session.close()
    assert done.returncode == 0, done.stderr
    assert f"replay {run_id}: t=" not in done.stderr  # no progress line in a pipe
    assert len(arrivals) > 20  # 3 s of frames at 0.1 s
    (wall0, sim0), (wall1, sim1) = arrivals[0], arrivals[-1]
    speed = (sim1 - sim0) / 1e9 / (wall1 - wall0)
    assert 2.0 < speed < 8.0  # x5; x1 would be 1


def test_a_replay_knows_where_the_recording_ends_and_says_so_in_its_progress(run_dir: Path, tmp_path: Path) -> None:
    last = max(message.log_time for _, _, message in iter_raw(run_dir / "run.mcap"))
    assert describe(run_dir / "run.mcap").end_ns == last
    cut = tmp_path / "cut.mcap"
    cut.write_bytes((run_dir / "run.mcap").read_bytes()[:-100])  # no summary: the end is not known
    assert describe(cut).end_ns is None
    from helpers.commands import on_a_terminal

    endpoint = loopback_endpoint(free_port())
    code, shown = on_a_terminal(["replay", str(run_dir / "run.mcap"), "--speed", "50", "--run-id", rid("replay-end"),
                                 "--listen", endpoint], timeout_s=60)
    assert code == 0, shown
    assert f"s of {last / 1e9:.2f} s" in shown  # the progress line, on a terminal


def test_the_replay_clock_pauses_and_changes_speed_from_where_it_is() -> None:
    from readers.replay import ReplayClock

    clock = ReplayClock(2.0)
    clock.start(10 * 10**9)
    t0 = time.monotonic()
    assert clock.due(12 * 10**9) == pytest.approx(t0 + 1.0, abs=0.05)  # 2 sim s at x2
    clock.sent(11 * 10**9)
    assert clock.control(paused=True, speed=0) and clock.due(12 * 10**9) is None
    assert not clock.control(paused=True, speed=0)  # no change, nothing to tell
    assert clock.control(paused=False, speed=4.0)
    t1 = time.monotonic()
    assert clock.due(13 * 10**9) == pytest.approx(t1 + 0.5, abs=0.05)  # on from 11 s, 2 sim s at x4
    state = clock.state()
    assert (state.paused, state.speed, state.sim_time_ns) == (False, 4.0, 11 * 10**9)
    assert clock.control(paused=False, speed=float("nan")) is False  # a NaN speed leaves it as it is


def test_a_replay_that_fell_behind_goes_on_at_its_speed_rather_than_in_a_burst(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import readers.replay
    from readers.replay import ReplayClock

    wall = [100.0]
    monkeypatch.setattr(readers.replay.time, "monotonic", lambda: wall[0])
    clock = ReplayClock(2.0)
    clock.start(0)
    step_ns = 20_000_000
    out = []  # wall times of 300 frames, 20 ms of sim apart, published as each falls due
    for tick in range(300):
        if tick == 100:
            wall[0] += 1.5  # the replay stalls for 1.5 s
        due = clock.due(tick * step_ns)
        assert due is not None
        wall[0] = max(wall[0], due)
        out.append(wall[0])
        clock.sent(tick * step_ns)
    gaps = np.diff(out)
    assert gaps[:99] == pytest.approx(0.01)  # x2: 10 ms of wall per frame
    assert gaps[99] == pytest.approx(1.5)  # the stall
    assert gaps[100:] == pytest.approx(0.01)  # and after it x2 again: no burst to catch up


def _misses_of_one_broadcast(x_m: list[float], got: set[int], named: dict[int, int], tx_range_m: float) -> list:
    """The communication log's rows for a broadcast from UAV 1 among UAVs at `x_m` along a line, 10 m up.

    `got`: the ids it reached; `named`: the misses the MediumStep names, receiver id -> LinkOutcome.
    """
    n = len(x_m)
    position = np.array([[x, 0, 10] for x in x_m], np.float32)
    frame = StateFrame(5, 100_000_000, 20_000_000, True, (), np.arange(1, n + 1, dtype=np.uint32), position,
                       np.zeros_like(position), np.full(n, POWERED | AIRBORNE, np.uint32), np.ones(n, np.float32))
    msg_id = (1 << 32) | 1
    step = MediumStep(5, "medium", np.array([msg_id], np.uint64), np.array([1], np.uint32), np.array([1], np.uint32),
                      np.array([0], np.uint32), np.array([len(got)], np.uint32),
                      np.array([n - 1 - len(got)], np.uint32), np.array([5], np.uint64),
                      missed_message=np.zeros(len(named), np.uint32),
                      missed_receiver=np.array(list(named), np.uint32),
                      missed_outcome=np.array(list(named.values()), np.uint32))
    sent = {msg_id: logs._Sent(0.1, msg_id, "periodic", 1, 0)}
    rows = logs._missed([(100_000_000, 5, step)], {5: frame}, sent, {msg_id: got}, {1: tx_range_m},
                        lambda i: f"uav {i}")
    return [(r[4], r[5]) for r in rows]


def test_the_communication_log_names_misses_within_range_and_skips_the_fleet_beyond_it() -> None:
    """Tx range 50 m: 2 got it, 3 was faded, 4 missed it in range, 5 is 200 m away."""
    rows = _misses_of_one_broadcast([0, 10, 20, 30, 200], {2}, {3: LinkOutcome.LINK_FADED}, 50.0)
    assert rows == [("uav 3", "faded"), ("uav 4", "lost")]


def test_a_miss_the_medium_names_beyond_the_range_is_logged() -> None:
    """With fading, a link beyond the nominal range can get through and then be congested: the log keeps it."""
    rows = _misses_of_one_broadcast([0, 120], set(), {2: LinkOutcome.LINK_CONGESTED}, 100.0)
    assert rows == [("uav 2", "congested")]


def test_a_collision_is_logged_at_its_physics_step_with_the_speed_of_the_frame_before(tmp_path: Path) -> None:
    keys = Keys("crash")
    path = tmp_path / "run.mcap"
    recording = McapRecording.create(path)
    recording.add_attachment("basic.xml", "application/xml", BASIC.read_bytes())
    flying, crashed = frame(3, 0), frame(3, 1)
    flying.status[:], crashed.status[:] = AIRBORNE | POWERED, AIRBORNE | POWERED
    flying.velocity[1] = (3.0, 4.0, 0.0)
    crashed.status[1] |= COLLIDED  # the world stops a collided UAV in the frame of its tick
    events = EventBatch(tick=1, sim_time_ns=STEP_NS,
                        events=[Event(kind=EventKind.EVENT_COLLIDED, uav=2, other="tree", detail="",
                                      sim_time_ns=STEP_NS - 5_000_000)])  # between the two frames
    recording.write(keys.state, "utsim.v1.StateFrame", 0, 0, flying.encode())
    recording.write(keys.state, "utsim.v1.StateFrame", STEP_NS, 1, crashed.encode())  # the frame, then its events
    recording.write(keys.events, "utsim.v1.EventBatch", STEP_NS, 2, events.SerializeToString())
    recording.finish()
    logs.write_logs(path, tmp_path / "logs")
    [row] = read_csv(tmp_path / "logs" / "collisions.csv")
    assert (row["other"], float(row["time_s"]), float(row["speed_mps"])) == ("tree", 0.015, 5.0)
    [crash] = [r for r in read_csv(tmp_path / "logs" / "uav" / "drone 2.csv") if r["event"] == "collided"]
    assert float(crash["time_s"]) == 0.015


def test_the_first_scenarios_losses_of_separation_are_in_its_logs_summary_and_trajectories(
        run_dir: Path, logs_dir: Path, tmp_path: Path) -> None:
    """Drone 1 passes drones 2 and 3 within the default 32 m (5 m above and below it): two losses of
    separation, each foreseen by a conflict, in los.csv, conflicts.csv, both UAVs' logs and summary.json; the
    trajectories are sampled once a second from the frames; the report marks both where they began."""
    los, conflicts = read_csv(logs_dir / "los.csv"), read_csv(logs_dir / "conflicts.csv")
    assert [(r["uav"], r["other"]) for r in los] == [("drone 1", "drone 2"), ("drone 1", "drone 3")]
    assert all(0 < float(r["min_distance_m"]) < 32 and float(r["severity"]) == pytest.approx(
        1 - float(r["min_distance_m"]) / 32, abs=1e-3) and r["open_at_end"] == "0" for r in los)
    assert [(r["uav"], r["other"], r["lost_separation"]) for r in conflicts] == [
        ("drone 1", "drone 2", "1"), ("drone 1", "drone 3", "1")]
    assert all(float(c["start_s"]) < float(r["start_s"]) for c, r in zip(conflicts, los))  # foreseen
    safety = json.loads((run_dir / "summary.json").read_text())["safety"]
    assert safety["los"] == 2 and safety["los_time_s"] == pytest.approx(sum(float(r["duration_s"]) for r in los),
                                                                         abs=0.01)
    assert safety["los_severity_max"] == pytest.approx(max(float(r["severity"]) for r in los), abs=1e-3)
    assert safety["conflicts"] == 2 and safety["nmac"] == 0 and safety["los_uavs"] == 3
    two = read_csv(logs_dir / "uav" / "drone 2.csv")
    assert [r["other"] for r in two if r["event"] == "los_start"] == ["drone 1"]  # in the other UAV's log too
    rows = read_csv(logs_dir / "trajectories.csv")
    assert {r["uav"] for r in rows} == {"drone 1", "drone 2", "drone 3"}
    assert sorted({float(r["time_s"]) for r in rows})[:3] == [0.0, 1.0, 2.0]
    final = json.loads((run_dir / "summary.json").read_text())["final_positions"]
    last = [r for r in rows if r["uav"] == "drone 1"][-1]
    assert np.allclose([float(last["x_m"]), float(last["y_m"])], final["1"][:2], atol=1.0)
    from readers.report import marks, tracks

    timed = tracks(run_dir / "run.mcap", {1: "drone 1", 2: "drone 2", 3: "drone 3"})
    hits, losses = marks(timed, [], [tuple(r.values()) for r in los])
    assert not hits and len(losses) == 2
    start = float(los[0]["start_s"])
    gap = float(np.hypot(*(losses[0][0] - losses[0][1])))
    assert gap < 32 + 0.2 * 10, (start, gap)  # the pair where it began (the track's sample just before)


def test_logs_do_not_depend_on_the_order_samples_of_one_time_were_recorded_in(tmp_path: Path) -> None:
    keys = Keys("order")
    world_events = EventBatch(tick=1, sim_time_ns=STEP_NS, events=[
        Event(kind=EventKind.EVENT_DETECTED, uav=1, other="drone 2", detail="9.00 m"),
        Event(kind=EventKind.EVENT_COLLIDED, uav=2, other="tree", detail=""),
        Event(kind=EventKind.EVENT_COLLIDED, uav=3, other="house", detail="")])
    host_events = EventBatch(tick=1, sim_time_ns=STEP_NS, events=[
        Event(kind=EventKind.EVENT_COMMAND, uav=1, other="", detail="goto"),
        Event(kind=EventKind.EVENT_COLLIDED, uav=1, other="drone 3", detail="")])
    samples = [(keys.events, world_events), (keys.agent_events("agents"), host_events)]
    derived = []
    for name, order in (("a", samples), ("b", samples[::-1])):
        path = tmp_path / f"{name}.mcap"
        recording = McapRecording.create(path)
        recording.add_attachment("basic.xml", "application/xml", BASIC.read_bytes())
        recording.write(keys.state, "utsim.v1.StateFrame", 0, 0, frame(3, 0).encode())
        for key, batch in order:
            recording.write(key, "utsim.v1.EventBatch", STEP_NS, 1, batch.SerializeToString())
        recording.finish()
        logs.write_logs(path, tmp_path / name)
        derived.append({p.relative_to(tmp_path / name): p.read_bytes() for p in (tmp_path / name).rglob("*.csv")})
    assert derived[0] == derived[1]
    events = [r["event"] for r in read_csv(tmp_path / "a" / "uav" / "drone 1.csv")]
    assert events == ["collided", "command", "detected"]
    assert [r["uav"] for r in read_csv(tmp_path / "a" / "collisions.csv")] == ["drone 1", "drone 2", "drone 3"]


def _descriptor_set(message_class: type, reverse: bool, drop: str | None = None) -> bytes:
    """The FileDescriptorSet of a message type and its imports, dependencies first or last."""
    from google.protobuf import descriptor_pb2

    seen: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def visit(file: object) -> None:
        for dependency in file.dependencies:  # type: ignore[attr-defined]
            visit(dependency)
        proto = descriptor_pb2.FileDescriptorProto()
        file.CopyToProto(proto)  # type: ignore[attr-defined]
        seen.setdefault(proto.name, proto)

    visit(message_class.DESCRIPTOR.file)  # type: ignore[attr-defined]
    files = [f for name, f in seen.items() if name != drop]
    return descriptor_pb2.FileDescriptorSet(file=files[::-1] if reverse else files).SerializeToString()


def test_a_foreign_schemas_files_may_come_in_any_order_and_a_broken_one_is_a_clear_error() -> None:
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.records import Schema

    from utsim.recording import RecordingReadError, schema_class

    name = "foxglove.SceneUpdate"
    for reverse in (False, True):  # dependencies first, then last (MCAP requires no order)
        schema = Schema(id=1, name=name, encoding="protobuf", data=_descriptor_set(SceneUpdate, reverse))
        assert schema_class(schema).DESCRIPTOR.full_name == name
    missing = Schema(id=2, name=name, encoding="protobuf",
                     data=_descriptor_set(SceneUpdate, True, drop="google/protobuf/timestamp.proto"))
    with pytest.raises(RecordingReadError, match="imports google/protobuf/timestamp.proto, which it does not hold"):
        schema_class(missing)
    with pytest.raises(RecordingReadError, match="is not a FileDescriptorSet"):
        schema_class(Schema(id=3, name=name, encoding="protobuf", data=b"\xff\xff\xff"))



def _file(name: str, message: str, imports: tuple[str, ...] = ()) -> Any:
    from google.protobuf import descriptor_pb2

    proto = descriptor_pb2.FileDescriptorProto(name=name, package="cyc", dependency=list(imports))
    proto.message_type.add(name=message)
    return proto


@pytest.mark.parametrize(("files", "error"), [
    ((_file("a.proto", "A", ("b.proto",)), _file("b.proto", "B", ("a.proto",))),
     "a.proto -> b.proto -> a.proto is an import cycle"),
    ((_file("a.proto", "A", ("a.proto",)),), "a.proto -> a.proto is an import cycle"),
    ((_file("a.proto", "A"), _file("a.proto", "A")), "2 file descriptors for a.proto"),
    ((_file("a.proto", "Other"),), "missing that schema"),
])
def test_a_foreign_schema_in_a_cycle_holding_a_file_twice_or_without_its_type_is_a_clear_error(
        files: tuple[Any, ...], error: str) -> None:
    from google.protobuf import descriptor_pb2
    from mcap.records import Schema

    from utsim.recording import RecordingReadError, schema_class

    data = descriptor_pb2.FileDescriptorSet(file=files).SerializeToString()
    with pytest.raises(RecordingReadError, match=error):
        schema_class(Schema(id=1, name="cyc.A", encoding="protobuf", data=data))


def test_a_foreign_schema_gives_the_class_mcaps_protobuf_decoder_gives() -> None:
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.records import Schema

    from utsim.recording import schema_class

    schema = Schema(id=1, name="foxglove.SceneUpdate", encoding="protobuf", data=_descriptor_set(SceneUpdate, True))
    decoder = DecoderFactory().decoder_for("protobuf", schema)
    assert decoder is not None
    update = SceneUpdate()
    update.entities.add(id="uav 1").cubes.add().size.x = 2.0
    ours, theirs = schema_class(schema).FromString(update.SerializeToString()), decoder(update.SerializeToString())
    assert ours.DESCRIPTOR.full_name == theirs.DESCRIPTOR.full_name == "foxglove.SceneUpdate"
    assert ours.SerializeToString() == theirs.SerializeToString() == update.SerializeToString()
    assert ours.entities[0].id == "uav 1" and ours.entities[0].cubes[0].size.x == 2.0

def test_logs_on_a_terminal_show_how_far_into_the_recording_they_are(run_dir: Path, tmp_path: Path) -> None:
    from helpers.commands import on_a_terminal

    code, text = on_a_terminal(["logs", str(run_dir / "run.mcap"), "--out", str(tmp_path / "logs")])
    assert code == 0, text
    lines = [part for part in text.split("\r") if part.startswith(f"reading {run_dir / 'run.mcap'}: t=")]
    assert lines and lines[0].startswith(f"reading {run_dir / 'run.mcap'}: t=0 s of 2"), text
    quiet = utsim(["logs", str(run_dir / "run.mcap"), "--out", str(tmp_path / "piped")])
    assert quiet.returncode == 0 and "reading" not in quiet.stderr


def test_report_figures_stay_readable_for_busy_uavs_many_uavs_and_all_zero_data(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from readers import report as r

    captured: list[Any] = []
    real_save = r._save

    def keep(fig: Any, path: Path) -> Path:
        captured.append(fig)
        return real_save(fig, path)

    monkeypatch.setattr(r, "_save", keep)
    busy = [(0.1 * k, "received", f"uav{k % 40}", "periodic") for k in range(2000)]
    r.plot_timeline("busy", busy, tmp_path / "busy.png")
    labels = captured[-1].axes[0].texts
    assert 0 < len(labels) <= 1 / r.LABEL_GAP + 1  # not one per message: a readable row
    many = {f"uav {i}": np.array([[i, 0.0], [i, 10.0]]) for i in range(100)}
    r.plot_trajectories(many, None, tmp_path / "many.png")
    ax = captured[-1].axes[0]
    assert ax.get_legend() is None and "100 UAVs" in ax.get_title()
    csv_path = tmp_path / "zero.csv"
    csv_path.write_text(",".join(r.SWEEP_COLUMNS) + "\n20,0,0,0,0\n40,0,0,0,0\n")
    captured.clear()
    r.sweep_report(csv_path, tmp_path / "zero")
    assert [fig.axes[0].get_ylim()[0] for fig in captured] == [0, 0, 0]  # Figures 12, 13, 14 of all-zero data


def test_the_parts_of_a_recording_read_as_one_without_the_samples_a_restarted_recorder_was_handed_again(
        tmp_path: Path) -> None:
    """A recorder started again gets each publisher's newest sample; the part before may hold it already."""
    from mcap.writer import Writer

    from utsim.recording import iter_raw

    def part(path: Path, messages: list[tuple[str, int, bytes]]) -> None:
        with path.open("wb") as stream:
            writer = Writer(stream)
            writer.start()
            schema = writer.register_schema("x", "jsonschema", b"{}")
            channels = {topic: writer.register_channel(topic, "json", schema) for topic in ("a", "b")}
            for topic, t, data in messages:
                writer.add_message(channels[topic], log_time=t, data=data, publish_time=t)
            writer.finish()

    part(tmp_path / "run.mcap", [("a", 1, b"1"), ("a", 2, b"2"), ("b", 2, b"B")])
    part(tmp_path / "run.part2.mcap", [("a", 2, b"2"), ("b", 2, b"B"), ("a", 2, b"other"), ("a", 3, b"3")])
    read = [(c.topic, m.log_time, bytes(m.data)) for _, c, m in iter_raw(tmp_path / "run.mcap")]
    assert read == [("a", 1, b"1"), ("a", 2, b"2"), ("b", 2, b"B"), ("a", 2, b"other"), ("a", 3, b"3")]


def test_the_logs_keep_only_the_frames_of_the_last_sim_seconds_while_they_read(run_dir: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """`derive` works out each medium tick's misses a sim second after it and lets older frames go, so its memory
    does not grow with the recording's length (the basic run: 280 frames at 0.1 s)."""
    import readers.logs as logs_module

    kept: list[int] = []
    classify = logs_module._missed

    def counting(medium_ticks, frames, *args, **kwargs):  # type: ignore[no-untyped-def]
        kept.append(len(frames))
        return classify(medium_ticks, frames, *args, **kwargs)

    monkeypatch.setattr(logs_module, "_missed", counting)
    whole = logs_module.derive(run_dir / "run.mcap")
    assert len(kept) > 100 and max(kept) <= 25  # about two sim seconds of frames, never all 280
    monkeypatch.setattr(logs_module, "CLASSIFY_AFTER_NS", 10**15)  # everything at the end, all frames kept
    assert logs_module.derive(run_dir / "run.mcap").tables == whole.tables


def test_the_logs_are_written_while_the_recording_is_read_holding_seconds_of_rows_not_the_run(
        run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`utsim logs` hands each row over once no earlier one can come, so the rows held stay a few sim seconds'
    worth whatever the recording's length; the files are those of the whole tables sorted at once."""
    import readers.logs as logs_module

    held: list[int] = []
    split = logs_module._split

    def counting(rows, before_s):  # type: ignore[no-untyped-def]
        held.append(len(rows))
        return split(rows, before_s)

    batches: list[tuple[str, int]] = []

    class Counted(logs_module.LogFiles):
        def rows(self, table: str, rows: list[tuple[object, ...]]) -> None:
            batches.append((table, len(rows)))
            super().rows(table, rows)

    monkeypatch.setattr(logs_module, "_split", counting)
    written = Counted(tmp_path / "streamed")
    logs_module.derive(run_dir / "run.mcap", written)
    most_held = max(held)
    monkeypatch.setattr(logs_module, "HAND_OVER_EVERY_NS", 10**15)  # the oracle: every table sorted once, at the end
    monkeypatch.setattr(logs_module, "CLASSIFY_AFTER_NS", 10**15)
    whole = logs_module.derive(run_dir / "run.mcap")
    whole.write(tmp_path / "whole")
    files = sorted(p.relative_to(tmp_path / "whole") for p in (tmp_path / "whole").rglob("*.*"))
    assert files == sorted(p.relative_to(tmp_path / "streamed") for p in (tmp_path / "streamed").rglob("*.*"))
    for file in files:
        assert (tmp_path / "streamed" / file).read_bytes() == (tmp_path / "whole" / file).read_bytes(), file
    total = len(whole.tables["active_uavs"])  # one row a frame: 280
    assert total == 280 and written.counts["active_uavs"] == total
    assert sum(1 for table, n in batches if table == "active_uavs" and n) > 20  # handed over as it went
    assert most_held < total / 10  # about two of the run's 28 sim seconds held at a time
