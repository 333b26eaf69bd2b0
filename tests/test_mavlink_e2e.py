"""`utsim run --mavlink` end to end: a pymavlink ground station flies vehicle 0 of the paper's scenario."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from helpers.commands import BASIC, ROOT, rid
from helpers.mavsim import free_udp_port, wait_for
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from utsim import geo
from utsim.proto.utsim_pb2 import MavlinkFrames
from utsim.recording import decoded
from utsim.scenario import load


@contextlib.contextmanager
def _utsim_run(args: list[str]) -> Iterator[subprocess.Popen[str]]:
    """`utsim ARGS...` with its output piped, stopped on the way out if it is still running."""
    run = subprocess.Popen([sys.executable, "-m", "utsim", *args], cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        yield run
    finally:
        if run.poll() is None:
            run.terminate()
            run.wait(20)


def _ground_station(port: int, timeout_s: float = 60.0) -> tuple[mavutil.mavfile, object | None]:
    """A pymavlink ground station talking to the run's vehicle server at `port`, and the first HEARTBEAT it
    heard back (None: none within `timeout_s`), sending its own heartbeats as QGroundControl does."""
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    deadline, heartbeat = time.monotonic() + timeout_s, None
    while heartbeat is None and time.monotonic() < deadline:
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        heartbeat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    return gcs, heartbeat


def test_a_ground_station_sees_and_commands_a_vehicle_of_a_run(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("e2e-mavlink")
    no_orphans.append(run_id)
    port = free_udp_port()
    origin = load(BASIC).origin
    with _utsim_run(["run", str(BASIC), "--out", str(tmp_path), "--speed", "4", "--until", "40", "--run-id", run_id,
                     "--mavlink", "0", "--mavlink-server", str(port), "--mavlink-bind", "127.0.0.1"]) as run:
        gcs, heartbeat = _ground_station(port)
        assert heartbeat is not None, "no heartbeat from the run's vehicle"
        assert heartbeat.get_srcSystem() == 1 and heartbeat.autopilot == mav.MAV_AUTOPILOT_PX4
        assert heartbeat.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED  # it starts in the air, flying its plan
        target = np.array([0.0, 40.0, 20.0])
        lat, lon, alt = (float(v) for v in geo.enu_to_geodetic(origin, target))
        gcs.mav.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                                 float("nan"), round(lat * 1e7), round(lon * 1e7), alt)
        assert wait_for(gcs, "COMMAND_ACK", 10).result == mav.MAV_RESULT_ACCEPTED

        def near(m: object) -> bool:
            here = geo.geodetic_to_enu(origin, m.lat / 1e7, m.lon / 1e7, m.alt / 1000)  # type: ignore[attr-defined]
            return bool(np.linalg.norm(here - target) < 0.5)
        wait_for(gcs, "GLOBAL_POSITION_INT", 30, near)
        gcs.close()
        _, stderr = run.communicate(timeout=90)
    assert run.returncode == 0, stderr
    assert "MAVLink vehicle 0 (drone 1) system id 1: listening on udp port" in stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["mavlink"][0]["sysid"] == 1 and summary["mavlink"][0]["port"] == port
    assert summary["end_reason"] != "all UAVs done"  # a MAVLink vehicle keeps the run going
    *_, (_, last) = decoded(tmp_path / "run.mcap", "StateFrame")
    row = int(np.flatnonzero(last.ids == 1)[0])
    assert np.linalg.norm(last.position[row] - target) < 0.5
    out = [m for _, m in decoded(tmp_path / "run.mcap", "MavlinkFrames")]
    assert out and all(isinstance(m, MavlinkFrames) and m.sysid == 1 for m in out)
    parser = mav.MAVLink(None)
    kinds = {parser.decode(bytearray(f)).get_type() for m in out for f in m.frames}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "COMMAND_ACK", "COMMAND_INT"} <= kinds


def test_two_runs_at_once_in_client_mode_send_each_to_its_own_ports(tmp_path: Path, no_orphans: list[str]) -> None:
    """Each run's vehicle 0 sends to its own --mavlink-base-port and --mavlink-gcs-port: no cross-talk.

    Both vehicles have system id 1, so a listener tells them apart by the socket they send from:
    each listener hears one, and not the other run's.
    """
    import select
    import socket

    runs, listeners, ports = [], [], []
    try:
        for name in ("a", "b"):
            run_id = rid(f"e2e-mavlink-client-{name}")
            no_orphans.append(run_id)
            pair = []
            for _ in range(2):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.bind(("127.0.0.1", 0))
                sock.settimeout(30)
                pair.append(sock)
            listeners.append(pair)
            base, gcs = (s.getsockname()[1] for s in pair)
            ports.append((base, gcs))
            runs.append(subprocess.Popen(
                [sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path / name), "--speed", "4",
                 "--until", "16", "--run-id", run_id, "--mavlink", "0", "--mavlink-target", "127.0.0.1",
                 "--mavlink-base-port", str(base), "--mavlink-gcs-port", str(gcs)], cwd=ROOT,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        first_heard = float("inf")
        heard: dict[socket.socket, set[tuple[str, int]]] = {sock: set() for pair in listeners for sock in pair}
        parsers = {sock: mav.MAVLink(None) for sock in heard}
        deadline = time.monotonic() + 60
        while not all(heard.values()) or time.monotonic() < first_heard + 2.5:  # 2.5 s more: a stray one shows
            assert time.monotonic() < deadline, "no heartbeat on some port"
            for sock in select.select(list(heard), [], [], 0.2)[0]:
                data, sender = sock.recvfrom(65535)
                if any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                       for m in parsers[sock].parse_buffer(data) or []):
                    heard[sock].add(sender)
            if all(heard.values()) and first_heard == float("inf"):
                first_heard = time.monotonic()
        senders = []
        for base, gcs in listeners:
            assert len(heard[base]) == 1 and heard[base] == heard[gcs], heard  # one vehicle socket, on both ports
            senders.append(next(iter(heard[base])))
        assert senders[0] != senders[1]
        results = [run.communicate(timeout=90) for run in runs]
    finally:
        for sock in (s for pair in listeners for s in pair):
            sock.close()
        for run in runs:
            if run.poll() is None:
                run.terminate()
                run.wait(20)
    assert [run.returncode for run in runs] == [0, 0], [err for _, err in results]
    for name, (base, gcs) in zip("ab", ports):
        assert f"sending to 127.0.0.1:{base}, 127.0.0.1:{gcs}" in (tmp_path / name / "logs" / "agents.log").read_text()


def test_a_vehicle_disarmed_in_the_air_crashes_shows_on_the_ground_and_the_run_goes_on(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """PX4's force disarm (21196) in flight: the vehicle falls, hits the ground, and its ground station sees it
    there (on the ground, still, disarmed, flight termination, said in STATUSTEXT); its run, with no other UAV,
    goes on to --until rather than ending with it."""
    from utsim.scenario import dumps
    from utsim.scenario.generate import random_scenario

    run_id = rid("e2e-crash")
    no_orphans.append(run_id)
    scenario = tmp_path / "one.xml"
    scenario.write_bytes(dumps(random_scenario(1, 1000.0, 50.0, 2)))
    port = free_udp_port()
    with _utsim_run(["run", str(scenario), "--out", str(tmp_path / "run"),
                     "--speed", "4", "--until", "24", "--run-id", run_id, "--mavlink", "0",
                     "--mavlink-server", str(port), "--mavlink-bind", "127.0.0.1"]) as run:
        gcs, heartbeat = _ground_station(port)
        assert heartbeat is not None and heartbeat.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED  # flying its plan
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
        assert wait_for(gcs, "COMMAND_ACK", 10).result == mav.MAV_RESULT_ACCEPTED
        texts = []
        while not any("Collision" in t for t in texts):
            texts.append(wait_for(gcs, "STATUSTEXT", 20).text)
        assert texts[0] == "Disarmed by external command" and "Landing detected" not in texts
        assert texts[-1] == "Collision detected: motors stopped"
        state = wait_for(gcs, "EXTENDED_SYS_STATE", 5)
        assert state.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
        heartbeat = wait_for(gcs, "HEARTBEAT", 5)
        assert not heartbeat.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        assert heartbeat.system_status == mav.MAV_STATE_FLIGHT_TERMINATION
        positions = [wait_for(gcs, "GLOBAL_POSITION_INT", 5) for _ in range(5)]
        assert all(abs(p.relative_alt) < 100 and (p.vx, p.vy, p.vz) == (0, 0, 0) for p in positions)
        assert run.poll() is None  # the crash did not end the run
        gcs.close()
        _, stderr = run.communicate(timeout=90)
    assert run.returncode == 0, stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["end_reason"] == "until" and summary["collided"] == 1
