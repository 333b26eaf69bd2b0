"""`utsim view`: a run (or a replay) watched live in the browser, and optionally in Foxglove.

A passive consumer: it fetches the scenario with a join request (role ``recorder``, which
the world and ``utsim replay`` both answer) but declares no liveliness token, so it never
enters the world's lockstep barrier and the run never waits for it. Its update loop
decodes only the newest StateFrame, at most `max_rate_hz` times a wall second.
"""

from __future__ import annotations

import contextlib
import logging
import math
import secrets
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh

from utsim.errors import UtsimError, WireError
from utsim.foxglove import STATE_NAMES, states
from utsim.keys import ROOT, Keys
from utsim.messages import (
    AIRBORNE,
    AWAITING,
    COLLIDED,
    EMERGENCY,
    LOST,
    PLAN_DONE,
    POWERED,
    ReplayControl,
    StateFrame,
    parse,
)
from utsim.participant import WORLD, join
from utsim.scenario import Scenario, load, loads
from utsim.service import EXIT_INTERRUPTED, service_session
from utsim.signals import Caught
from utsim.zconfig import ZenohOptions, publisher
from viewer.config import ViewerConfig
from viewer.errors import ViewerError
from viewer.feed import RunFeed, Update
from viewer.frames import Counters, Headings, Throttle, encode_frame, scene_json
from viewer.web import PageServer

log = logging.getLogger(__name__)

DETAIL_PERIOD_S = 0.25
END_LINGER_S = 1.0
"""After the run's end, how long the last frames keep going out before an exit-on-end view stops."""
SLICE_S = 0.05

_BITS = ((POWERED, "powered"), (AIRBORNE, "airborne"), (COLLIDED, "collided"), (LOST, "lost"),
         (PLAN_DONE, "plan_done"), (EMERGENCY, "emergency"), (AWAITING, "awaiting"))


def discover_run(session: zenoh.Session, timeout_s: float, stopping: Callable[[], bool] = lambda: False) -> str | None:
    """The run id of the one run on the network: its world's liveliness token or its state frames (a replay).

    None when `stopping()` turns true first (looked at about every second).
    """
    found: set[str] = set()
    seen = threading.Event()

    def on_state(sample: zenoh.Sample) -> None:
        found.add(str(sample.key_expr).split("/")[1])
        seen.set()

    sub = session.declare_subscriber(f"{ROOT}/*/world/state", on_state)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            for reply in session.liveliness().get(f"{ROOT}/*/alive/world/world", timeout=1.0):
                if reply.ok is not None:
                    found.add(str(reply.ok.key_expr).split("/")[1])
            if found or seen.wait(0.2):
                break
            if stopping():
                return None
            if time.monotonic() > deadline:
                raise ViewerError(f"no run found on the zenoh network within {timeout_s:.0f} s "
                                  "(no world liveliness token, no state frames); give --run-id or --connect")
    finally:
        sub.undeclare()
    if len(found) > 1:
        raise ViewerError(f"several runs on the network: {', '.join(sorted(found))}; choose one with --run-id")
    return found.pop()


def uav_detail(frame: StateFrame, row: int, scenario: Scenario | None, feed: RunFeed) -> dict[str, Any]:
    """What the panel of one UAV shows: its state now, its last messages and its event log."""
    uav = int(frame.ids[row])
    status = int(frame.status[row])
    x, y, z = (float(v) for v in frame.position[row])
    vx, vy, vz = (float(v) for v in frame.velocity[row])
    name, kind = f"uav{uav}", ""
    if scenario is not None and 0 < uav <= len(scenario.uavs):
        name, kind = scenario.uavs[uav - 1].name, scenario.uavs[uav - 1].type.name
    names = party_names(scenario)
    messages = [{**m, "other_name": names.get(int(m["other"]), f"uav{m['other']}")}  # type: ignore[call-overload]
                for m in feed.uav_messages(uav)]
    return {"type": "detail", "id": uav, "name": name, "uav_type": kind,
            "state": STATE_NAMES[int(states(np.array([status]))[0])],
            "flags": [label for bit, label in _BITS if status & bit], "t": frame.sim_time_ns / 1e9,
            "position_m": [round(x, 2), round(y, 2), round(z, 2)],
            "speed_mps": round(math.sqrt(vx * vx + vy * vy + vz * vz), 2), "climb_mps": round(vz, 2),
            "battery": round(float(frame.battery[row]), 4),
            "messages": messages, "events": feed.uav_events(uav)[::-1]}


def party_names(scenario: Scenario | None) -> dict[int, str]:
    """Who may send or receive, by id: the UAVs, then the ground stations and satellites (radio sites)."""
    if scenario is None:
        return {}
    return {**{u.id: u.name for u in scenario.uavs}, **{s.id: s.name for s in scenario.radio_sites}}


class Viewer:
    """The update loop: feed -> page frames, UAV details, Foxglove visual layer."""

    def __init__(self, session: zenoh.Session, keys: Keys, config: ViewerConfig, page: PageServer,
                 foxglove: Any | None = None) -> None:
        self._session = session
        self.keys = keys
        self._config = config
        self._page = page
        self._foxglove = foxglove
        self.feed = RunFeed(keys)
        self._headings = Headings()
        self._throttle = Throttle(config.max_rate_hz)
        self.scenario: Scenario | None = None
        self._scenario_lock = threading.Lock()
        self._last: StateFrame | None = None
        self._next_detail_s = 0.0
        self.frames_sent = 0
        self.world_gone = threading.Event()
        self._control = publisher(session, keys.replay_control, keys.message_type(keys.replay_control))

    def control(self, paused: bool, speed: float) -> None:
        """Steer the replay being watched (a run that is not a replay ignores it)."""
        self._control.put(ReplayControl(paused=paused, speed=speed).SerializeToString())

    def on_replay_state(self, sample: zenoh.Sample) -> None:
        try:
            state = parse(ReplayControl, sample.payload.to_bytes())
        except WireError as exc:
            log.debug("ignoring a replay state: %s", exc)
            return
        self._page.send_text({"type": "replay", "paused": state.paused, "speed": round(float(state.speed), 4),
                              "t": state.sim_time_ns / 1e9})

    def close(self) -> None:
        self._control.undeclare()

    def on_world_token(self, sample: zenoh.Sample) -> None:
        """The world's liveliness token went away: the run is over (or its link is), nothing more will come."""
        if sample.kind == zenoh.SampleKind.DELETE:
            log.info("the world of run %s is gone", self.keys.run_id)
            self.world_gone.set()

    def set_scenario(self, scenario: Scenario | None, step_ns: int | None) -> None:
        with self._scenario_lock:
            self.scenario = scenario
        if scenario is not None and step_ns:
            self.feed.expect(step_ns, len(scenario.uavs))
        self._page.set_scene(scene_json(scenario, self.keys.run_id))
        if self._foxglove is not None:
            self._foxglove.set_scenario(scenario)

    def fetch_scenario(self, name: str, timeout_s: float) -> None:
        """Ask the run (world or replay) for its scenario; runs on its own thread."""
        try:
            reply = join(self._session, self.keys, "recorder", name, timeout_s=timeout_s)
            scenario = loads(bytes(reply.scenario_xml), reply.scenario_name or "scenario.xml")
        except UtsimError as exc:
            log.warning("view of %s without its scene (buildings, stations, names; it shows the frames that come): %s",
                        self.keys.run_id, exc)
            return
        log.info("scene of %s: %s, %d UAVs", self.keys.run_id, scenario.name, len(scenario.uavs))
        self.set_scenario(scenario, int(reply.step_ns))

    def step(self, now_s: float) -> Update | None:
        """One update if due: returns what was collected (None when not due)."""
        if not self._throttle.due(now_s):
            return None
        update = self.feed.collect()
        frame = update.frame
        if frame is not None:
            self._last = frame
            heading = self._headings.update(frame.ids, frame.velocity)
            counters = Counters(update.realtime_factor, update.messages_per_s, self.feed.ended is not None)
            self._page.broadcast_frame(encode_frame(frame, heading, update.arcs, counters))
            self.frames_sent += 1
            if self._foxglove is not None:
                self._foxglove.on_frame(frame)
        if update.restarted:
            self._page.restart()
        if update.new_events:
            self._page.send_text({"type": "events", "events": update.new_events[-50:]}, keep=True)
        if update.ended is not None:
            self._page.send_text({"type": "end", "reason": update.ended.reason,
                                  "t": update.ended.sim_time_ns / 1e9})
        if now_s >= self._next_detail_s and self._last is not None:
            self._next_detail_s = now_s + DETAIL_PERIOD_S
            self._details(self._last)
        return update

    def _details(self, frame: StateFrame) -> None:
        wanted = self._page.selections()
        if not wanted:
            return
        rows = {int(uav): row for row, uav in enumerate(frame.ids.tolist()) if int(uav) in wanted}
        with self._scenario_lock:
            scenario = self.scenario
        self._page.send_details({uav: uav_detail(frame, row, scenario, self.feed) for uav, row in rows.items()})

    def wait_s(self, now_s: float) -> float:
        return min(SLICE_S, self._throttle.wait_s(now_s))


def main(config: ViewerConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None,
         on_ready: Any | None = None) -> int:
    """Serve the view until an interrupt or `stop` (0 after SIGTERM or `stop`, 130 after Ctrl-C), or the run's
    end with `exit_on_end` (0); a failure is raised (utsim.service). `on_ready(page_url, foxglove_port)` is
    called once serving.
    """
    scenario = load(config.scenario_path) if config.scenario_path else None
    signals = Caught()
    with signals.handling(), service_session("view", zenoh_options) as session, contextlib.ExitStack() as parts:
        page = PageServer(config.host, config.port)
        parts.callback(page.stop)
        page.start()
        live = None
        if config.foxglove_port is not None:
            from viewer.foxglove_live import FoxgloveLive
            try:
                live = FoxgloveLive(scenario, config.host, config.foxglove_port)
            except RuntimeError as exc:
                raise ViewerError(f"cannot serve Foxglove on {config.host}:{config.foxglove_port}: {exc}") from exc
            parts.callback(live.close)
        log.info("view on %s%s", page.url, f" (Foxglove ws://{config.host}:{live.port})" if live else "")
        if on_ready is not None:
            on_ready(page.url, live.port if live else None)
        run_id = config.run_id or discover_run(
            session, config.join_timeout_s, lambda: signals.stop.is_set() or (stop is not None and stop.is_set()))
        if run_id is None:
            log.info("view stopped by %s while looking for a run", signal.Signals(signals.signal or 15).name)
            return EXIT_INTERRUPTED if signals.signal == signal.SIGINT else 0
        keys = Keys(run_id)
        viewer = Viewer(session, keys, config, page, live)
        parts.callback(viewer.close)
        for declaration in viewer.feed.subscribe(session):
            parts.enter_context(declaration)
        parts.enter_context(session.liveliness().declare_subscriber(keys.alive(*WORLD), viewer.on_world_token,
                                                                    history=True))
        parts.enter_context(session.declare_subscriber(keys.replay_state, viewer.on_replay_state))
        page.on_control = viewer.control
        if scenario is not None:
            viewer.set_scenario(scenario, None)
        else:
            viewer.set_scenario(None, None)
            name = config.name or f"viewer-{secrets.token_hex(3)}"
            threading.Thread(target=viewer.fetch_scenario, args=(name, config.join_timeout_s),
                             name="viewer-join", daemon=True).start()
        log.info("watching run %s", run_id)
        return _serve(viewer, config, signals, stop)


def _serve(viewer: Viewer, config: ViewerConfig, signals: Caught, stop: threading.Event | None) -> int:
    end_at: float | None = None
    while True:
        now = time.monotonic()
        if signals.stop.is_set():
            log.info("view of %s stopped by %s", viewer.keys.run_id, signal.Signals(signals.signal or 15).name)
            return EXIT_INTERRUPTED if signals.signal == signal.SIGINT else 0
        if stop is not None and stop.is_set():
            return 0
        viewer.step(now)
        if config.exit_on_end and end_at is None and (viewer.feed.ended is not None or viewer.world_gone.is_set()):
            end_at = now + END_LINGER_S
        if end_at is not None and now >= end_at:
            log.info("run %s ended; view stops", viewer.keys.run_id)
            return 0
        time.sleep(viewer.wait_s(time.monotonic()) or 0.005)
