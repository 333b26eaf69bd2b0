"""The live view: binary frames and down-sampling, the zenoh feed, Foxglove live, and the page in headless Chromium.

The end-to-end test runs `utsim run --view` (real CLI), opens the page in Debian's chromium through
chromedriver, counts the drawn markers, clicks a UAV with the mouse and reads its panel; then replays
the recording and watches the replay with `utsim view`.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zenoh
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from helpers import browser
from helpers.commands import BASIC, ROOT, rid, start, utsim
from websockets.sync.client import connect

from utsim.foxglove import SCENE_STATIC, SCENE_UAVS, STATE_NAMES
from utsim.keys import Keys
from utsim.messages import (
    AIRBORNE,
    COLLIDED,
    EMERGENCY,
    LOST,
    POWERED,
    DeliveryBatch,
    Event,
    EventBatch,
    EventKind,
    MediumStep,
    StateFrame,
    UavMessage,
)
from utsim.recording import decoded
from utsim.scenario import Scenario, load
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session, publisher, sim_time_attachment
from viewer.feed import RunFeed
from viewer.foxglove_live import FoxgloveLive
from viewer.frames import HEADER_BYTES, Counters, Headings, Throttle, decode_frame, encode_frame, scene_json
from viewer.service import END_LINGER_S

STEP_NS = 20_000_000
FOXGLOVE_SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]


def frame_of(n: int, tick: int = 7, seed: int = 0) -> StateFrame:
    rng = np.random.default_rng(seed)
    status = rng.choice(np.array([POWERED, POWERED | AIRBORNE, POWERED | AIRBORNE | COLLIDED, LOST,
                                  POWERED | AIRBORNE | EMERGENCY], np.uint32), n)
    return StateFrame(tick=tick, sim_time_ns=tick * STEP_NS, step_ns=STEP_NS, lockstep=True, answered=(),
                      ids=np.arange(1, n + 1, dtype=np.uint32),
                      position=rng.uniform(-500, 500, (n, 3)).astype(np.float32),
                      velocity=rng.uniform(-5, 5, (n, 3)).astype(np.float32), status=status,
                      battery=np.ones(n, np.float32))


# --- down-sampling and the binary frame ------------------------------------------------------------

@pytest.mark.parametrize("tick_hz, rate_hz", [(50, 15), (1000, 15), (5000, 10), (5, 15)])
def test_updates_leave_at_most_the_rate_whatever_the_tick_rate(tick_hz: float, rate_hz: float) -> None:
    throttle = Throttle(rate_hz)
    wall_s = np.arange(0, 10.0, 1.0 / tick_hz)  # ten seconds of frames arriving at tick_hz
    sent = [t for t in wall_s if throttle.due(float(t))]
    assert len(sent) <= 10 * rate_hz + 1
    assert len(sent) >= min(10 * tick_hz, 10 * rate_hz) * 0.9  # and the view does not starve
    assert np.diff(sent).min() >= 1.0 / rate_hz - 1.0 / tick_hz - 1e-9


def test_a_throttle_needs_a_positive_rate() -> None:
    with pytest.raises(ValueError, match="max_rate_hz must be positive"):
        Throttle(0)


@pytest.mark.parametrize("n, arcs", [(0, 0), (3, 2), (10_000, 2000)])
def test_a_frame_is_one_binary_message_of_typed_arrays(n: int, arcs: int) -> None:
    frame = frame_of(n)
    pairs = np.column_stack([np.arange(arcs) % max(n, 1) + 1, (np.arange(arcs) + 1) % max(n, 1) + 1]).astype(np.uint32)
    heading = Headings().update(frame.ids, frame.velocity)
    data = encode_frame(frame, heading, pairs, Counters(realtime_factor=2.5, messages_per_s=42.0, ended=True))
    assert len(data) == HEADER_BYTES + 16 * n + 8 * arcs + n
    got = decode_frame(data)
    assert (got.n, got.tick, got.sim_time_ns) == (n, frame.tick, frame.sim_time_ns)
    assert got.realtime_factor == pytest.approx(2.5) and got.messages_per_s == pytest.approx(42.0) and got.ended
    np.testing.assert_array_equal(got.ids, frame.ids)
    np.testing.assert_array_equal(got.x, frame.position[:, 0])
    np.testing.assert_array_equal(got.y, frame.position[:, 1])
    moving = np.hypot(frame.velocity[:, 0], frame.velocity[:, 1]) >= 0.2
    np.testing.assert_allclose(got.heading[moving], np.arctan2(frame.velocity[moving, 1], frame.velocity[moving, 0]),
                               atol=1e-6)
    assert not got.heading[~moving].any()  # a UAV first seen hovering points east
    np.testing.assert_array_equal(got.arcs, pairs)
    names = [STATE_NAMES[s] for s in got.state]
    status = frame.status
    assert names.count("collided") == int(((status & COLLIDED) != 0).sum())
    assert names.count("lost") == int(((status & LOST) != 0).sum())
    assert names.count("emergency") == int(((status & EMERGENCY) != 0).sum())
    airborne = ((status & AIRBORNE) != 0) & ((status & (COLLIDED | LOST)) == 0)
    assert got.airborne == int(airborne.sum()) and got.collided == int(((status & COLLIDED) != 0).sum())
    # every array starts 4-byte aligned so the page can view it as a typed array without copying
    assert (HEADER_BYTES % 8, (HEADER_BYTES + 16 * n) % 4) == (0, 0)


def test_a_hovering_uav_keeps_its_heading() -> None:
    headings = Headings()
    ids = np.array([1, 2], np.uint32)
    first = headings.update(ids, np.array([[0, 3, 0], [-2, 0, 0]], np.float32))
    np.testing.assert_allclose(first, [np.pi / 2, np.pi])
    still = headings.update(ids, np.array([[0.01, 0, 0], [0, -4, 0]], np.float32))
    np.testing.assert_allclose(still, [np.pi / 2, -np.pi / 2])


def test_a_truncated_frame_is_refused() -> None:
    data = encode_frame(frame_of(5), np.zeros(5, np.float32), np.zeros((0, 2), np.uint32), Counters())
    with pytest.raises(ValueError, match="expected"):
        decode_frame(data[:-1])
    with pytest.raises(ValueError, match="not a UTV1"):
        decode_frame(b"nope" + data[4:])


def test_the_scene_holds_buildings_uavs_and_ranges_of_the_first_scenario() -> None:
    scenario = load(BASIC)
    scene = scene_json(scenario, "r1")
    assert [o["name"] for o in scene["objects"]] == [o.name for o in scenario.objects]
    assert scene["uavs"]["names"] == [u.name for u in scenario.uavs]
    assert scene["uavs"]["sensing_m"] == [u.type.sensing_range_m for u in scenario.uavs]
    assert scene["uavs"]["tx_m"] == [u.type.tx_range_m for u in scenario.uavs]
    x0, y0, x1, y1 = scene["bounds"]
    for uav in scenario.uavs:
        assert x0 <= uav.position[0] <= x1 and y0 <= uav.position[1] <= y1
    assert json.loads(json.dumps(scene)) == scene


# --- the zenoh feed --------------------------------------------------------------------------------

def test_the_feed_lists_a_loss_of_separation_with_both_uavs_but_not_in_the_runs_events() -> None:
    from viewer.feed import Raw

    keys = Keys("pairs")
    feed = RunFeed(keys)
    batch = EventBatch(tick=10, sim_time_ns=10 * STEP_NS)
    for kind, ns, distance in ((EventKind.EVENT_LOS_START, 7 * STEP_NS, 0.0),
                               (EventKind.EVENT_LOS_END, 9 * STEP_NS, 12.5)):
        batch.pairs.kind.append(kind)
        batch.pairs.uav.append(2)
        batch.pairs.other_uav.append(3)
        batch.pairs.sim_time_ns.append(ns)
        batch.pairs.distance_m.append(distance)
        batch.pairs.severity.append(0.6 if distance else 0.0)
        batch.pairs.time_to_los_s.append(0.0)
        batch.pairs.open_at_end.append(False)
    new: list[dict[str, object]] = []
    feed._decode(Raw(keys.events, 10 * STEP_NS, batch.SerializeToString(), 0), new)
    assert new == []  # hundreds a second in a dense fleet: kept out of the run's list
    for me, them in ((2, "3"), (3, "2")):
        assert [(e["kind"], e["other"], e["detail"]) for e in feed.uav_events(me)] == [
            ("los_start", them, ""), ("los_end", them, "12.50 m")]


def test_the_feed_keeps_the_newest_frame_and_counts_messages_and_arcs() -> None:
    keys = Keys(rid("view-feed"))
    endpoint = loopback_endpoint(free_port())
    pub_side = open_session(ZenohOptions(listen=(endpoint,)))
    sub_side = open_session(ZenohOptions(connect=(endpoint,)))
    feed = RunFeed(keys)
    feed.expect(STEP_NS, 3)
    subs = feed.subscribe(sub_side)
    synced = threading.Semaphore(0)
    probe = sub_side.declare_subscriber(keys.end, lambda s: synced.release())
    try:
        # a reliable, blocking publisher per key, each waited for until the feed's subscription reached it: no
        # sample is dropped for want of a subscriber known yet, or of room on a loaded machine
        state, deliveries, medium, world_events, end = (
            publisher(pub_side, key) for key in (keys.state, keys.deliveries("medium", "agents"),
                                                 keys.step("medium", "medium"), keys.events, keys.end))
        wait_until(lambda: all(p.matching_status.matching for p in (state, deliveries, medium, world_events, end)),
                   10.0, "the feed's and the probe's subscriptions")
        for tick in range(1, 101):
            state.put(frame_of(3, tick).encode(), attachment=sim_time_attachment(tick * STEP_NS))
        msgs = [UavMessage(msg_id=(1 << 32) | k, kind=1, sender=1) for k in range(3)]
        batch = DeliveryBatch(100, "agents", np.array([2, 3, 2], np.uint32), np.array([0, 1, 2], np.uint32), msgs)
        deliveries.put(batch.encode(), attachment=sim_time_attachment(100 * STEP_NS))
        step = MediumStep.empty(100, "medium")
        step.msg_ids = np.arange(5, dtype=np.uint64)
        for name in ("kinds", "senders", "priorities", "delivered", "dropped", "faded", "congested"):
            setattr(step, name, np.ones(5, np.uint32))
        step.sent_ticks = np.full(5, 99, np.uint64)
        medium.put(step.encode(), attachment=sim_time_attachment(100 * STEP_NS))
        events = EventBatch(tick=100, sim_time_ns=100 * STEP_NS,
                            events=[Event(kind=EventKind.EVENT_TOOK_OFF, uav=2, uav_name="drone 2")])
        world_events.put(events.SerializeToString(), attachment=sim_time_attachment(100 * STEP_NS))
        end.put(b"")
        assert synced.acquire(timeout=10)
        # and what the feed took in, before it decodes it: the last frame and the three other samples
        wait_until(lambda: feed.backlog() == (100 * STEP_NS, 3), 10.0, "the feed's last frame and three samples")
        update = feed.collect()
        assert update.frame is not None and update.frame.tick == 100  # the newest one, not all 100
        assert update.messages_per_s == 5.0
        np.testing.assert_array_equal(update.arcs, [[1, 2], [1, 3], [1, 2]])
        assert [e["kind"] for e in update.new_events] == ["took_off"]
        assert feed.uav_events(2)[0]["name"] == "drone 2"
        assert [m["dir"] for m in feed.uav_messages(1)] == ["sent"] * 3
        assert feed.collect().frame is None  # nothing new
        state.put(frame_of(4, 101).encode(), attachment=sim_time_attachment(101 * STEP_NS))  # not the run's fleet
        end.put(b"")
        assert synced.acquire(timeout=10)
        wait_until(lambda: feed.backlog()[0] == 101 * STEP_NS, 10.0, "the foreign frame")
        assert feed.collect().frame is None
    finally:
        probe.undeclare()
        for sub in subs:
            sub.undeclare()
        sub_side.close()
        pub_side.close()


def wait_until(done: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Look at `done` every 10 ms until it holds; fail naming `what` was waited for after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f"waited {timeout_s:g} s for {what}"
        time.sleep(0.01)


# --- Foxglove live ---------------------------------------------------------------------------------

def _foxglove_text(ws, op: str, timeout_s: float = 10.0) -> dict:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(message, str) and json.loads(message).get("op") == op:
            return json.loads(message)
    raise AssertionError(f"no {op!r} from the Foxglove server")


def test_foxglove_live_advertises_the_visual_layer_and_sends_it() -> None:
    scenario = load(BASIC)
    live = FoxgloveLive(scenario, "127.0.0.1", 0)
    try:
        live.on_frame(frame_of(3, 1))  # the first frame makes the channels
        # foxglove-sdk 0.30 speaks the Foxglove WebSocket protocol under its current name, foxglove.sdk.v1
        # (the successor of foxglove.websocket.v1: same JSON ops and binary message frames).
        with connect(f"ws://127.0.0.1:{live.port}", subprotocols=FOXGLOVE_SUBPROTOCOLS) as ws:
            assert ws.subprotocol in FOXGLOVE_SUBPROTOCOLS
            assert _foxglove_text(ws, "serverInfo")["name"] == "utsim"
            channels: dict[str, dict] = {}
            deadline = time.monotonic() + 10
            while not {SCENE_STATIC, SCENE_UAVS} <= set(channels) and time.monotonic() < deadline:
                for ch in _foxglove_text(ws, "advertise")["channels"]:
                    channels[ch["topic"]] = ch
            assert {SCENE_STATIC, SCENE_UAVS} <= set(channels)
            uavs = channels[SCENE_UAVS]
            assert (uavs["encoding"], uavs["schemaName"]) == ("protobuf", "foxglove.SceneUpdate")
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": uavs["id"]}]}))
            tick = 1
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                tick += 20  # 0.4 s of sim time: every frame is due
                live.on_frame(frame_of(3, tick))
                try:
                    message = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(message, bytes) and message[0] == 0x01:
                    sub_id, log_time = struct.unpack_from("<IQ", message, 1)
                    update = SceneUpdate.FromString(message[13:])
                    break
            else:
                raise AssertionError("no message on the subscribed channel")
    finally:
        live.close()
    assert sub_id == 7 and log_time % STEP_NS == 0
    assert sorted(e.id for e in update.entities) == sorted(f"uav/{u.name}" for u in scenario.uavs)


# --- the page, end to end --------------------------------------------------------------------------

def _need_browser() -> None:
    if browser.missing():
        pytest.fail(f"the live-view test needs Debian's chromium and chromium-driver ({', '.join(browser.missing())} "
                    "missing): run `make browser-tools` (as root: apt-get install -y chromium chromium-driver)")


def _chrome():  # type: ignore[no-untyped-def]
    _need_browser()
    return browser.chrome()


def _until(what: str, check, timeout_s: float = 30.0, proc: subprocess.Popen | None = None):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        assert proc is None or proc.poll() is None, f"the run ended before {what}"
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _page_up(port: int) -> bool:
    import urllib.request
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1) as response:
            return response.status == 200
    except OSError:
        return False


def _stop(proc: subprocess.Popen) -> None:  # type: ignore[type-arg]
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_the_page_draws_every_uav_and_a_click_opens_its_panel(tmp_path: Path, no_orphans: list[str]) -> None:
    if not shutil.which("chromium") and not browser.CHROMIUM.exists():
        pytest.fail("chromium is missing: run `make browser-tools`")
    scenario = load(BASIC)
    run_id = rid("view-e2e")
    no_orphans.append(run_id)
    port, fox_port = free_port(), free_port()
    out = tmp_path / "run"
    run = start(["run", str(BASIC), "--out", str(out), "--run-id", run_id, "--speed", "1.5", "--view", str(port),
                 "--foxglove-port", str(fox_port)], tmp_path / "run.log")
    driver = None
    try:
        _until("the page", lambda: _page_up(port), 60, run)
        driver = _chrome()
        driver.get(f"http://127.0.0.1:{port}/")
        view = "window.utsimView"
        _until("a frame with every UAV in the air", lambda: driver.execute_script(
            f"const f = {view}.lastFrame(); return f && f.airborne === f.n && {view}.scene().uavs.ids.length > 0"), 60,
            run)
        frame = driver.execute_script(f"return {view}.lastFrame()")
        assert frame["n"] == len(scenario.uavs)
        assert driver.execute_script(f"return {view}.drawnMarkers()") == frame["airborne"] == frame["n"]
        in_the_air = sum(s in ("flying", "emergency") for s in frame["states"])
        assert frame["airborne"] == in_the_air
        assert driver.find_element("id", "airborne").text == str(frame["airborne"])
        # at 1280 px every header item shows in full (it wraps rather than cuts), list numbers have room
        # for two digits, and no UAV label is drawn over another
        cut = driver.execute_script("""return [...document.querySelectorAll('header > *')].filter((e) => {
            const r = e.getBoundingClientRect(); return r.right > window.innerWidth || r.width === 0; }).map((e) => e.id)""")
        assert cut == []
        indent = driver.execute_script("return parseFloat(getComputedStyle(document.querySelector('ol')).paddingLeft)")
        assert indent >= 30
        assert 0 < driver.execute_script(f"return {view}.drawnLabels()") <= frame["n"]

        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By

        driver.find_element(By.ID, "pause").click()  # hold the picture still, then click a marker on it
        assert driver.execute_script(f"return {view}.paused()")
        frame = driver.execute_script(f"return {view}.lastFrame()")
        row = next(i for i, s in enumerate(frame["states"]) if s == "flying")
        uav_id = frame["ids"][row]
        at = driver.execute_script(f"return {view}.markerAt(arguments[0])", uav_id)
        canvas = driver.find_element(By.ID, "map")
        size = canvas.size
        ActionChains(driver).move_to_element_with_offset(canvas, round(at["x"] - size["width"] / 2),
                                                         round(at["y"] - size["height"] / 2)).click().perform()
        assert driver.execute_script(f"return {view}.selected()") == uav_id
        name = scenario.uavs[uav_id - 1].name
        _until("the UAV's details", lambda: driver.find_elements(By.ID, "panel-events"), 15, run)
        # read in one script: the panel is drawn again as details come, which leaves found elements stale
        shown = driver.execute_script("return ['panel-name', 'panel-id', 'panel-state', 'panel'].map("
                                      "(id) => document.getElementById(id).innerText)")
        assert shown[:3] == [name, str(uav_id), frame["states"][row]] and shown[2] == "flying"
        assert "sensing" in shown[3]
        driver.save_screenshot(str(tmp_path / "view.png"))
        assert (tmp_path / "view.png").stat().st_size > 10_000
        with connect(f"ws://127.0.0.1:{fox_port}", subprotocols=FOXGLOVE_SUBPROTOCOLS) as fox:  # Foxglove live too
            topics = {ch["topic"] for ch in _foxglove_text(fox, "advertise")["channels"]}
        assert SCENE_UAVS in topics
        driver.find_element(By.ID, "pause").click()
        later = _until("frames after resuming", lambda: (f := driver.execute_script(f"return {view}.lastFrame()"))
                       and f["tick"] > frame["tick"] and f, 30, run)
        assert later["n"] == len(scenario.uavs)
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors
        assert run.wait(120) == 0, (tmp_path / "run.log").read_text()[-2000:]
    finally:
        if driver is not None:
            driver.quit()
        _stop(run)
    viewer_log = (out / "logs" / "viewer.log").read_text()
    assert "ended; view stops" in viewer_log
    joined = [e.other for _, b in decoded(out / "run.mcap", "EventBatch") for e in b.events
              if e.kind == EventKind.EVENT_PARTICIPANT_JOINED]
    assert sorted(joined) == ["agents/agents", "medium/medium", "recorder/recorder"]  # the view never joined ticks

    # The recording replayed over zenoh, watched by `utsim view` the same way.
    replay_id = rid("view-replay")
    no_orphans.append(replay_id)
    zport, vport = free_port(), free_port()
    replay = start(["replay", str(out / "run.mcap"), "--run-id", replay_id, "--speed", "4", "--loop", "--quiet",
                    "--listen", loopback_endpoint(zport)], tmp_path / "replay.log")
    viewer = start(["view", "--run-id", replay_id, "--port", str(vport), "--connect", loopback_endpoint(zport)],
                   tmp_path / "view.log")
    driver = None
    try:
        _until("the replay's page", lambda: _page_up(vport), 60, viewer)
        with connect(f"ws://127.0.0.1:{vport}/ws") as ws:
            scene = None
            deadline = time.monotonic() + 30
            frames = []
            while len(frames) < 3 and time.monotonic() < deadline:
                message = ws.recv(timeout=30)
                if isinstance(message, str) and json.loads(message)["type"] == "scene":
                    scene = json.loads(message)
                elif isinstance(message, bytes):
                    frames.append(decode_frame(message))
            assert scene is not None and scene["uavs"]["names"] == [u.name for u in scenario.uavs]
            assert len(frames) == 3 and all(f.n == len(scenario.uavs) for f in frames)
            assert frames[-1].sim_time_ns != frames[0].sim_time_ns

            # The page steers the replay: pause stops its frames, resume at 8x plays them on.
            ws.send(json.dumps({"op": "control", "paused": True, "speed": 0}))
            _replay_state(ws, lambda s: s["paused"])
            _frames_for(ws, 0.3)  # what was on its way
            held = _frames_for(ws, 1.0)
            assert len({f.sim_time_ns for f in held}) <= 1, "frames advanced while the replay was paused"
            ws.send(json.dumps({"op": "control", "paused": False, "speed": 8}))
            _replay_state(ws, lambda s: not s["paused"] and s["speed"] == 8)
            moving = _frames_for(ws, 1.0)
            assert len({f.sim_time_ns for f in moving}) >= 3

        # The same from the page's Pause button, in the browser.
        from selenium.webdriver.common.by import By

        driver = _chrome()
        driver.get(f"http://127.0.0.1:{vport}/")
        view = "window.utsimView"
        _until("the replay's state on the page", lambda: driver.execute_script(f"return {view}.replay()"), 30, viewer)
        driver.find_element(By.ID, "pause").click()
        _until("the replay paused", lambda: driver.execute_script(f"const r = {view}.replay(); return r && r.paused"),
               15, viewer)
        assert driver.find_element(By.ID, "status").text.startswith("replay paused")
        assert driver.find_element(By.ID, "pause").text == "Resume"
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors
    finally:
        if driver is not None:
            driver.quit()
        _stop(viewer)
        _stop(replay)
    assert viewer.returncode == 0, (tmp_path / "view.log").read_text()[-2000:]


def _replay_state(ws, wanted, timeout_s: float = 15.0) -> dict:  # type: ignore[no-untyped-def]
    """The first replay state message from the page server for which `wanted(state)` holds."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = ws.recv(timeout=timeout_s)
        if isinstance(message, str):
            state = json.loads(message)
            if state["type"] == "replay" and wanted(state):
                return state
    raise AssertionError("the replay never reported the state asked for")


def _frames_for(ws, seconds: float) -> list:  # type: ignore[no-untyped-def]
    frames, deadline = [], time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        try:
            message = ws.recv(timeout=left)
        except TimeoutError:
            break
        if isinstance(message, bytes):
            frames.append(decode_frame(message))
    return frames


def test_a_plain_utsim_view_finds_the_run_going_on_on_this_machine(tmp_path: Path, no_orphans: list[str],
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from cli import local_runs

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "runtime"))  # this test's runs only, and its children's
    run_id = rid("view-local")
    no_orphans.append(run_id)
    run_log = tmp_path / "run.log"
    run = start(["run", str(BASIC), "--out", str(tmp_path / "out"), "--run-id", run_id, "--speed", "1"], run_log)
    viewers = []
    try:
        _until("the run's entry", lambda: [r.run_id for r in local_runs.running()] == [run_id], 60, run)
        for name, extra in (("plain", []), ("by-id", ["--run-id", run_id])):  # no --connect either way
            log = tmp_path / f"view-{name}.log"
            viewers.append(start(["view", "--port", str(free_port()), "--join-timeout", "30", *extra], log))
            _until(f"the {name} view to find the run", lambda: f"watching run {run_id}" in log.read_text(), 40,
                   viewers[-1])
            assert f"run {run_id} on this machine, world on tcp/127.0.0.1:" in log.read_text()
    finally:
        for viewer in viewers:
            _stop(viewer)
        _stop(run)
    assert local_runs.running() == [] and not list(local_runs.folder().glob("*.json"))  # gone with the run


@contextlib.contextmanager
def _page_fed(tmp_path: Path, scenario: Scenario, frame: StateFrame,
              move: Callable[[StateFrame], None] = lambda frame: None):  # type: ignore[no-untyped-def]
    """A `utsim view` of `scenario` in a thread and headless Chromium on its page, fed `frame` at 50 Hz
    (`move` changes it before each put); yields the browser driver. The page logs no error meanwhile."""
    from utsim.scenario import dumps

    _need_browser()
    scenario_path = tmp_path / "fleet.xml"
    scenario_path.write_bytes(dumps(scenario))
    with browser.fed_page(scenario_path, frame, move, run_id=rid("view-fed")) as driver:
        yield driver
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors


def test_the_page_stays_smooth_at_10000_uavs(tmp_path: Path) -> None:
    """10,000 UAVs published at 50 Hz: the page gets at most the view's rate and draws every marker."""
    from utsim.scenario.generate import random_scenario

    n = 10_000

    def fly(frame: StateFrame) -> None:
        frame.position[:, :2] += frame.velocity[:, :2] * 0.02

    with _page_fed(tmp_path, random_scenario(n, 1000.0, 50.0, 3), frame_of(n), fly) as driver:
        view = "window.utsimView"
        _until("a 10,000-UAV frame", lambda: driver.execute_script(
            f"const f = {view}.lastFrame(); return f && f.n === {n} && {view}.scene().uavs.ids.length === {n}"), 60)
        first, since = driver.execute_script(f"return {view}.received()"), time.monotonic()
        _until("20 frames more", lambda: driver.execute_script(f"return {view}.received()") - first >= 20, 30)
        assert time.monotonic() - since >= 1.5  # down-sampled server-side to the view's 10 Hz (50 Hz: 0.4 s)
        assert driver.execute_script(f"return {view}.drawnMarkers()") == n  # (how fast: benchmarks/view_draw.py)
        driver.save_screenshot(str(tmp_path / "view-10k.png"))


def test_the_map_draws_the_airspace_zones_active_or_not_and_its_corridors(tmp_path: Path) -> None:
    scenario = load(ROOT / "scenarios" / "airspace" / "zones.xml")
    scene = scene_json(scenario, "r1")
    hospital, stadium = scene["zones"]
    assert (hospital["name"], hospital["kind"], hospital["from_s"], hospital["until_s"]) == ("hospital", "no-fly",
                                                                                            60.0, 600.0)
    assert hospital["polygon"] == [[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]]
    assert (stadium["centre"], stadium["radius_m"]) == ([300.0, 300.0], 40.0)
    assert scene["corridors"] == [{"name": "east", "points": [[-400.0, 100.0], [400.0, 100.0]], "width_m": 20.0,
                                   "direction": "forward"}]
    frame = frame_of(1)
    frame.status[:] = POWERED | AIRBORNE
    with _page_fed(tmp_path, scenario, frame) as driver:  # sim time from 0: the hospital is not active yet
        view = "window.utsimView"
        _until("the frame on the page", lambda: driver.execute_script(
            f"const f = {view}.lastFrame(); return f && f.n === 1"), 60)
        assert driver.execute_script(f"return {view}.drawnZones()") == {"active": 1, "inactive": 1, "corridors": 1}


def test_uavs_at_the_areas_corners_and_edges_are_drawn_with_their_labels_on_the_map(tmp_path: Path) -> None:
    from dataclasses import replace

    from utsim.scenario.generate import random_scenario
    from utsim.scenario.model import Area

    square = random_scenario(8, 200.0, 50.0, 1)
    assert square.area is not None
    top = square.area.high[2]
    scenario = replace(square, area=Area((-400.0, -120.0, 0.0), (400.0, 120.0, top)))  # wider than the page
    (x0, y0, _), (x1, y1, _) = scenario.area.low, scenario.area.high
    frame = frame_of(8)
    frame.position[:, 0] = [x0, x1, x0, x1, x0, x1, (x0 + x1) / 2, (x0 + x1) / 2]  # corners, then edge middles
    frame.position[:, 1] = [y0, y0, y1, y1, (y0 + y1) / 2, (y0 + y1) / 2, y0, y1]
    frame.velocity[:] = 0
    frame.status[:] = POWERED | AIRBORNE
    with _page_fed(tmp_path, scenario, frame) as driver:
        view = "window.utsimView"
        _until("the frame on the page", lambda: driver.execute_script(
            f"const f = {view}.lastFrame(); return f && f.n === 8 && {view}.drawnLabels() === 8"), 60)
        assert driver.execute_script(f"return {view}.drawnMarkers()") == 8
        size = driver.execute_script(f"return {view}.size()")
        boxes = driver.execute_script(f"return {view}.labelBoxes()")
        outside = [b for b in boxes if b["x"] < 0 or b["y"] < 0 or b["x"] + b["w"] > size["w"]
                   or b["y"] + b["h"] > size["h"]]
        assert len(boxes) == 8 and not outside, (size, outside)
        for uav_id in range(1, 9):  # and every marker with room for its arrowhead (1.4 x 8 px)
            at = driver.execute_script(f"return {view}.markerAt(arguments[0])", uav_id)
            assert 12 <= at["x"] <= size["w"] - 12 and 12 <= at["y"] <= size["h"] - 12, (uav_id, at, size)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 0)])
def test_the_view_stops_at_once_on_a_signal_while_it_looks_for_a_run(tmp_path: Path, signum: int, code: int) -> None:
    from helpers.commands import start

    port = free_port()
    proc = start(["view", "--port", str(port), "--join-timeout", "60", "--listen", f"tcp/127.0.0.1:{free_port()}"],
                 tmp_path / "view.log")
    try:
        _until("the page", lambda: _page_up(port), 60, proc)  # serving: now looking for a run that is not there
        proc.send_signal(signum)
        assert proc.wait(20) == code  # well before its 60 s join timeout
    finally:
        _stop(proc)
    assert "while looking for a run" in (tmp_path / "view.log").read_text()


def test_on_a_terminal_the_runs_view_stays_up_after_the_run_until_ctrl_c(tmp_path: Path, no_orphans: list[str]) -> None:
    import os
    import pty

    run_id = rid("view-kept")
    no_orphans.append(run_id)
    port = free_port()
    leader, follower = pty.openpty()
    run = subprocess.Popen([sys.executable, "-m", "utsim", "--log-level", "WARNING", "run", str(BASIC), "--out",
                            str(tmp_path / "out"), "--run-id", run_id, "--until", "3", "--view", str(port)],
                           cwd=ROOT, stdin=subprocess.DEVNULL, stdout=follower, stderr=follower, start_new_session=True)
    os.close(follower)
    shown = bytearray()

    def read() -> None:
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:
                return
            if not chunk:
                return
            shown.extend(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        _until("the run to end and its view to stay", lambda: b"showing the end of the run" in shown, 90, run)
        assert (tmp_path / "out" / "summary.json").is_file() and _page_up(port)
        time.sleep(2 * END_LINGER_S)  # well past when an unattended view would have stopped
        assert run.poll() is None and _page_up(port)
        os.killpg(run.pid, signal.SIGINT)  # Ctrl-C
        assert run.wait(30) == 0
    finally:
        _stop(run)
        reader.join(5)
        os.close(leader)
    assert not _page_up(port)


def test_a_uavs_panel_names_the_ground_station_and_satellite_it_talks_to_as_the_map_does() -> None:
    from utsim.scenario import load
    from viewer.service import uav_detail

    scenario = load(ROOT / "scenarios" / "messages" / "stations.xml")
    sites = {s.kind: s for s in scenario.radio_sites}
    feed = RunFeed(Keys(rid("view-names")))
    feed.messages.extend([(10 * 10**9, sites["groundStation"].id, 1, "request", 1),
                          (11 * 10**9, 1, sites["satellite"].id, "periodic", 2), (12 * 10**9, 2, 1, "periodic", 3)])
    frame = frame_of(len(scenario.uavs), 120)
    detail = uav_detail(frame, 0, scenario, feed)
    assert [(m["dir"], m["other_name"]) for m in detail["messages"]] == [
        ("received", scenario.uavs[1].name), ("sent", sites["satellite"].name),
        ("received", sites["groundStation"].name)]
    assert {s["name"] for s in scene_json(scenario, "x")["sites"]} == {"control", "sat 1"}  # the map's names


def test_a_replays_next_loop_starts_the_views_events_and_messages_over() -> None:
    keys = Keys(rid("view-loop"))
    feed = RunFeed(keys)

    def arrive(key: str, data: bytes, sim_ns: int) -> None:
        feed.on_sample(type("Sample", (), {"kind": zenoh.SampleKind.PUT, "key_expr": key,  # what zenoh hands over
                                           "payload": zenoh.ZBytes(data),
                                           "attachment": zenoh.ZBytes(sim_time_attachment(sim_ns))})())

    def took_off(tick: int) -> bytes:
        return EventBatch(tick=tick, sim_time_ns=tick * STEP_NS,
                          events=[Event(kind=EventKind.EVENT_TOOK_OFF, uav=2, uav_name="drone 2")]).SerializeToString()

    def delivery(tick: int) -> bytes:
        msgs = [UavMessage(msg_id=(1 << 32) | tick, kind=1, sender=1)]
        return DeliveryBatch(tick, "agents", np.array([2], np.uint32), np.array([0], np.uint32), msgs).encode()

    for loop in range(2):
        arrive(keys.events, took_off(10), 10 * STEP_NS)
        arrive(keys.deliveries("medium", "agents"), delivery(10), 10 * STEP_NS)
        arrive(keys.state, frame_of(3, 10).encode(), 10 * STEP_NS)
        first = feed.collect()
        arrive(keys.state, frame_of(3, 50).encode(), 50 * STEP_NS)
        feed.collect()
        assert first.restarted == (loop == 1)
        assert [e["kind"] for e in first.new_events] == ["took_off"]
        assert len(feed.uav_events(2)) == 1  # once, not once per loop
        assert [m["dir"] for m in feed.uav_messages(2)] == ["received"]  # and its delivery kept, once


def test_a_view_that_cannot_start_says_why_in_one_line_with_exit_code_2_like_every_service(tmp_path: Path) -> None:
    """Its page port taken, or its scenario file missing: one line naming what, exit code 2."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = utsim(["view", "--run-id", rid("noview"), "--port", str(port), "--listen", "tcp/127.0.0.1:0"],
                     timeout_s=60)
    assert done.returncode == 2 and f"utsim view: cannot serve on http://127.0.0.1:{port}/" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    missing = tmp_path / "missing.xml"
    done = utsim(["view", "--run-id", rid("noview"), "--scenario", str(missing), "--port", "0",
                  "--listen", "tcp/127.0.0.1:0"], timeout_s=60)
    assert done.returncode == 2 and f"utsim view: {missing}: no such file" in done.stderr, done.stderr
