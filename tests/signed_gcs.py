"""A pymavlink ground station run on another host: signed, unsigned and wrongly signed commands to one vehicle.

Usage: python signed_gcs.py HOST PORT KEY_HEX LAT_E7 LON_E7 ALT_M BAD_LAT_E7 BAD_LON_E7
Prints one JSON line: what each of the three ground stations heard back.
"""

from __future__ import annotations

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"  # signing needs MAVLink 2; pymavlink's connections speak 1 unless told

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav


def connect(host: str, port: int, key: bytes | None) -> mavutil.mavfile:
    gcs = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=190,
                                     dialect="common")
    if key is not None:
        gcs.setup_signing(key, sign_outgoing=True)
    return gcs


def reposition(gcs: mavutil.mavfile, lat_e7: int, lon_e7: int, alt_m: float) -> int | None:
    """DO_REPOSITION to a point; the MAV_RESULT of the ack, or None when none came within 2 s."""
    gcs.mav.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                             float("nan"), lat_e7, lon_e7, alt_m)
    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=2.0)
    return None if ack is None else int(ack.result)


def main(argv: list[str]) -> dict[str, object]:
    host, port, key = argv[0], int(argv[1]), bytes.fromhex(argv[2])
    lat, lon, alt, bad_lat, bad_lon = int(argv[3]), int(argv[4]), float(argv[5]), int(argv[6]), int(argv[7])
    good = connect(host, port, key)
    deadline = time.monotonic() + 60
    heartbeat = None
    while heartbeat is None and time.monotonic() < deadline:
        good.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        heartbeat = good.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    result: dict[str, object] = {"heartbeat": heartbeat is not None}
    if heartbeat is None:
        return result
    result["signed"] = reposition(good, lat, lon, alt)
    for name, bad_key in (("unsigned", None), ("wrong_key", b"w" * 32)):
        bad = connect(host, port, bad_key)
        bad.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        result[name] = reposition(bad, bad_lat, bad_lon, alt)
        bad.close()
    positions = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        msg = good.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1.0)
        if msg is not None:
            positions.append((msg.lat, msg.lon, msg.alt / 1000))
            if abs(msg.lat - lat) < 50 and abs(msg.lon - lon) < 50 and abs(msg.alt / 1000 - alt) < 0.5:
                break
    result["last_position"] = positions[-1] if positions else None
    good.close()
    return result


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])), flush=True)
