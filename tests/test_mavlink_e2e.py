"""`utsim run --mavlink` end to end: a pymavlink ground station flies vehicle 0 of the paper's scenario."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from conftest import BASIC, ROOT, rid
from mavsim import free_udp_port, wait_for
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from utsim import geo
from utsim.proto.utsim_pb2 import MavlinkFrames
from utsim.recording import decoded
from utsim.scenario import load


def test_a_ground_station_sees_and_commands_a_vehicle_of_a_run(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("e2e-mavlink")
    no_orphans.append(run_id)
    port = free_udp_port()
    origin = load(BASIC).origin
    run = subprocess.Popen([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path), "--speed", "4",
                            "--until", "40", "--run-id", run_id, "--mavlink", "0", "--mavlink-server", str(port),
                            "--mavlink-bind", "127.0.0.1"], cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                         dialect="common")
        deadline = time.monotonic() + 60
        heartbeat = None
        while heartbeat is None and time.monotonic() < deadline:
            gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            heartbeat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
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
    finally:
        if run.poll() is None:
            run.terminate()
            run.wait(20)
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


def test_in_client_mode_a_run_sends_to_the_ports_it_is_given(tmp_path: Path, no_orphans: list[str]) -> None:
    """Two runs on one machine stay apart: this one's vehicle 0 sends to BASE+0 and GCS, not 14540 and 14550."""
    import socket

    run_id = rid("e2e-mavlink-client")
    no_orphans.append(run_id)
    listeners = []
    for _ in range(2):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(30)
        listeners.append(sock)
    base, gcs = (s.getsockname()[1] for s in listeners)
    run = subprocess.Popen([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path), "--speed", "4",
                            "--until", "4", "--run-id", run_id, "--mavlink", "0", "--mavlink-target", "127.0.0.1",
                            "--mavlink-base-port", str(base), "--mavlink-gcs-port", str(gcs)], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for sock in listeners:
            parser = mav.MAVLink(None)
            heartbeats = []
            while not heartbeats:
                heartbeats = [m for m in parser.parse_buffer(sock.recv(65535)) or [] if m.get_type() == "HEARTBEAT"]
            assert heartbeats[0].get_srcSystem() == 1 and heartbeats[0].autopilot == mav.MAV_AUTOPILOT_PX4
        _, stderr = run.communicate(timeout=90)
    finally:
        for sock in listeners:
            sock.close()
        if run.poll() is None:
            run.terminate()
            run.wait(20)
    assert run.returncode == 0, stderr
    assert f"sending to 127.0.0.1:{base}, 127.0.0.1:{gcs}" in (tmp_path / "logs" / "agents.log").read_text()
