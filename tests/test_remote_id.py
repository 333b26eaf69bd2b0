"""Broadcast Remote ID (agents.comms.remote_id): a message of the medium once a second, and Open Drone ID over MAVLink.

tests/data/remote_id.xml: three UAVs hovering 10 m up for 5 s with `<airspace remoteId="true">`,
a and b 15 m apart (within the 50 m transmit range and the 20 m within which a UAV processes
what it hears), c 300 m away.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from pathlib import Path

import numpy as np
from helpers import PointMassWorld, uav
from helpers.commands import rid, utsim
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.comms.remote_id import uas_id
from agents.mavlink.telemetry import Telemetry
from utsim import geo
from utsim.proto.utsim_pb2 import MESSAGE_REMOTE_ID
from utsim.scenario.model import Airspace

SCENARIO = Path(__file__).parent / "data" / "remote_id.xml"


def test_a_receiver_in_range_logs_one_remote_id_a_second_and_one_beyond_it_none(
        tmp_path: Path, no_orphans: list[str]) -> None:
    no_orphans.append(rid("remote-id"))
    done = utsim(["run", str(SCENARIO), "--out", str(tmp_path / "run"), "--run-id", rid("remote-id")])
    assert done.returncode == 0, done.stderr
    sent = json.loads((tmp_path / "run" / "summary.json").read_text())["messages"]
    assert sent["remote_id"] == 3 * 5  # every UAV, at 1, 2, 3, 4 and 5 s
    logs = utsim(["logs", str(tmp_path / "run" / "run.mcap"), "--out", str(tmp_path / "logs")])
    assert logs.returncode == 0, logs.stderr
    with open(tmp_path / "logs" / "communication.csv", newline="") as stream:
        heard = Counter((r["sender"], r["receiver"]) for r in csv.DictReader(stream)
                        if r["type"] == "remote_id" and r["outcome"] == "delivered")
    # the broadcasts of 1 to 4 s are delivered a tick later, within the run; the last one as it ends
    assert heard[("a", "b")] >= 4 and heard[("b", "a")] >= 4
    assert heard[("a", "b")] == heard[("b", "a")] <= 5
    assert not any("c" in pair for pair in heard), "c is beyond the transmit range: it hears none, and none hear it"


def test_remote_id_says_who_where_and_the_operators_place_with_ids_unique_among_the_hosts_messages() -> None:
    craft = [uav(7, (0.0, 0.0, 10.0), ["wait 5"]), uav(9, (15.0, 0.0, 10.0), ["wait 5"])]
    pilots = Autopilots.for_uavs(craft, 1_000_000_000, airspace=Airspace(remote_id=True))
    world = PointMassWorld(craft)
    sent = []
    for _ in range(int(3.5 * 50)):
        obs = world.observe()
        command = pilots.step(obs)
        sent.append(command.transmissions)
        world.apply(command)
    ids = np.concatenate([s.msg_id for s in sent])
    assert ids.size == np.unique(ids).size, "Remote ID and periodic messages share each sender's numbering"
    remote = [s.take(s.kind == MESSAGE_REMOTE_ID) for s in sent]
    remote = [r for r in remote if len(r)]
    assert len(remote) == 3 and all(len(r) == 2 for r in remote)  # at 1, 2 and 3 s, both UAVs
    first = remote[0]
    assert first.text.tolist() == [uas_id(7), uas_id(9)] == ["UTSIM0000000007", "UTSIM0000000009"]
    assert np.allclose(first.operator, pilots.nav.home) and np.allclose(first.position, [[0, 0, 10], [15, 0, 10]],
                                                                         atol=0.05)
    assert Autopilots.for_uavs(craft, 1_000_000_000).remote_id is None  # not asked for: none


def test_open_drone_id_over_mavlink_matches_the_vehicle_and_is_not_sent_without_remote_id() -> None:
    craft = uav(1, (20.0, 30.0, 12.0), ["setSpeed 3", "move x60 y12 z30"])
    pilots = Autopilots.for_uavs([craft], 1_000_000_000, airspace=Airspace(remote_id=True))
    world = PointMassWorld([craft])
    for _ in range(5 * 50):
        world.apply(pilots.step(world.observe()))
    telemetry = Telemetry(pilots, 0)
    location = telemetry.drone_id_location()
    assert location is not None
    lat, lon, alt = geo.enu_to_geodetic(pilots.handler.origin, pilots.nav.position[0])
    assert (location.latitude, location.longitude) == (round(float(lat) * 1e7), round(float(lon) * 1e7))
    assert abs(location.altitude_geodetic - float(alt)) < 0.01 and location.status == mav.MAV_ODID_STATUS_AIRBORNE
    assert abs(location.speed_horizontal - round(float(np.hypot(*pilots.nav.velocity[0, :2])) * 100)) <= 1
    assert location.timestamp == round((pilots.nav.now_ns / 1e9) % 3600.0, 1)
    basic = telemetry.drone_id_basic()
    assert basic is not None and bytes(basic.uas_id).rstrip(b"\0") == uas_id(1).encode()
    system = telemetry.drone_id_system()
    home_lat, home_lon, _ = geo.enu_to_geodetic(pilots.handler.origin, pilots.nav.home[0])
    assert system is not None and (system.operator_latitude, system.operator_longitude) == (
        round(float(home_lat) * 1e7), round(float(home_lon) * 1e7))
    silent = Telemetry(Autopilots.for_uavs([craft], 1_000_000_000), 0)
    assert silent.drone_id_basic() is None and silent.drone_id_location() is None and silent.drone_id_system() is None
