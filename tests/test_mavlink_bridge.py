"""The zenoh side of MAVLink: mirrored frames, and `utsim mavlink-bridge` turning them into UDP endpoints."""

from __future__ import annotations

import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from helpers import uav
from helpers.commands import BASIC, ROOT, rid
from helpers.mavsim import Bench, free_udp_port, until, wait_for
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from agents.mavlink.bridge import Bridge, BridgeConfig, wanted_sysids
from utsim import zconfig
from utsim.errors import UtsimError
from utsim.keys import Keys
from utsim.proto.utsim_pb2 import MavlinkFrames


def start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as stream:
        return subprocess.Popen([sys.executable, "-m", "utsim", *args], cwd=ROOT, stdout=stream,
                                stderr=subprocess.STDOUT, start_new_session=True)


def test_frames_injected_from_zenoh_are_handled_and_answered_on_the_mirror() -> None:
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        arm = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        out: list[bytes] = []
        with bench.lock:
            bench.endpoints.frames()  # forget what was sent so far
        bench.endpoints.inject(1, [bytes(arm.pack(gcs))])

        def acked() -> bool:
            with bench.lock:
                for _, frames_in, frames_out in bench.endpoints.frames():
                    assert frames_in == []  # frames from zenoh are not mirrored back onto it
                    out.extend(frames_out)
            parser = mav.MAVLink(None)
            return any(parser.decode(bytearray(f)).get_type() == "COMMAND_ACK" for f in out)
        until(acked)
        assert bench.pilots.nav.armed[0]


def test_bridge_forwards_out_frames_to_udp_and_publishes_what_comes_back() -> None:
    keys = Keys("bridge-test")
    endpoint = zconfig.loopback_endpoint(zconfig.free_port())
    vehicle_side = zconfig.open_session(zconfig.ZenohOptions(listen=(endpoint,)))
    bridge_side = zconfig.open_session(zconfig.ZenohOptions(connect=(endpoint,)))
    gcs_port = free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", gcs_port))
    gcs.settimeout(10)
    back: queue.Queue[MavlinkFrames] = queue.Queue()
    sub = vehicle_side.declare_subscriber(keys.mavlink(3, "in"),
                                          lambda s: back.put(MavlinkFrames.FromString(s.payload.to_bytes())))
    bridge = Bridge(bridge_side, BridgeConfig(run_id=keys.run_id, udp_target="127.0.0.1", base_port=gcs_port - 2,
                                              gcs_port=gcs_port, bind_host="127.0.0.1"))
    thread = threading.Thread(target=bridge.serve, daemon=True)
    thread.start()
    try:
        vehicle = mav.MAVLink(None, srcSystem=3, srcComponent=1)
        heartbeat = bytes(mav.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(vehicle))
        pub = zconfig.publisher(vehicle_side, keys.mavlink(3, "out"), keys.message_type(keys.mavlink(3, "out")))
        data = b""
        deadline = time.monotonic() + 20
        while not data:  # the bridge's subscription may need a moment to reach the publisher
            assert time.monotonic() < deadline, "the bridge forwarded nothing"
            pub.put(MavlinkFrames(sim_time_ns=1, sysid=3, frames=[heartbeat]).SerializeToString(),
                    attachment=zconfig.sim_time_attachment(1))
            try:
                gcs.settimeout(0.5)
                data, addr = gcs.recvfrom(65535)
            except TimeoutError:
                continue
        assert data == heartbeat
        command = bytes(mav.MAVLink_command_long_message(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(
            mav.MAVLink(None, srcSystem=255)))
        gcs.sendto(command, addr)
        got = back.get(timeout=10)
        assert got.sysid == 3 and list(got.frames) == [command]
        vehicle_side.put(keys.end, b"")
        thread.join(10)
        assert not thread.is_alive()
    finally:
        bridge.close()
        sub.undeclare()
        gcs.close()
        bridge_side.close()
        vehicle_side.close()
    assert isinstance(zenoh.Locality.REMOTE, zenoh.Locality)


def test_mavlink_bridge_command_line_relays_a_vehicle_of_a_run(tmp_path: Path, no_orphans: list[str]) -> None:
    """World and agent host by hand; `utsim mavlink-bridge` gives the vehicle a UDP endpoint elsewhere."""
    run_id = rid("bridge-e2e")
    no_orphans.append(run_id)
    world_ep = zconfig.loopback_endpoint(zconfig.free_port())
    gcs_port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, dialect="common")
    procs = [
        start(["world", str(BASIC), "--run-id", run_id, "--listen", world_ep, "--expect", "agents:1", "--speed", "4",
               "--until", "20"], tmp_path / "world.log"),
        start(["agents", "--run-id", run_id, "--connect", world_ep, "--listen",
               zconfig.loopback_endpoint(zconfig.free_port()), "--mavlink", "0", "--mavlink-server",
               str(free_udp_port()), "--mavlink-bind", "127.0.0.1"], tmp_path / "agents.log"),
        start(["mavlink-bridge", "--run-id", run_id, "--connect", world_ep, "--udp-target", "127.0.0.1",
               "--base-port", str(gcs_port), "--gcs-port", str(gcs_port), "--sysids", "1"], tmp_path / "bridge.log"),
    ]
    try:
        heartbeat = wait_for(gcs, "HEARTBEAT", 60)
        assert heartbeat.get_srcSystem() == 1
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 3.0, -1, 0, 0, 0, 0)
        assert wait_for(gcs, "COMMAND_ACK", 20).result == mav.MAV_RESULT_ACCEPTED
        assert procs[0].wait(60) == 0
        assert procs[1].wait(30) == 0
        assert procs[2].wait(30) == 0
        # the world stayed until the agent host had its RunEnd and left, rather than vanishing first
        assert "is gone" not in (tmp_path / "agents.log").read_text()
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(20)
        gcs.close()
    assert "forwarded" in (tmp_path / "bridge.log").read_text()


def test_the_bridge_takes_system_ids_and_names_the_one_that_is_not() -> None:
    assert wanted_sysids("all") is None
    assert wanted_sysids("1,3-4") == {1, 3, 4}
    for bad, says in (("0", "no system id 0 (system ids are 1..250: a vehicle's index + 1)"),
                      ("249-251", "no system id 251"), ("one", "'one': expected system ids or ranges A-B")):
        with pytest.raises(UtsimError) as info:
            wanted_sysids(bad)
        assert says in str(info.value)
