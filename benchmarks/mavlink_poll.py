"""What an agent host's MAVLink endpoints cost per tick while no ground station talks to them.

    .venv/bin/python benchmarks/mavlink_poll.py [--vehicles 250] [--ticks 200]

Every tick the host looks for what each vehicle received (`MavlinkEndpoints.poll`). It
does so with one select over every vehicle's socket, reading only those where datagrams
wait, so idle vehicles cost almost nothing; this prints the cost of one poll of N idle
vehicles (250 is the most system ids a run can have).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.autopilot import Autopilots
from agents.mavlink.config import MavlinkConfig
from agents.mavlink.endpoints import MavlinkEndpoints
from utsim.scenario import Uav, UavType
from utsim.scenario.values import Source
from utsim.zconfig import free_port


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=250)
    parser.add_argument("--ticks", type=int, default=200)
    args = parser.parse_args()
    source = Source("bench.xml", 1)
    uavs = [Uav(i + 1, f"uav {i + 1}", UavType(), (3.0 * i, 0.0, 10.0), (0.0, 0.0, 0.0), (), source)
            for i in range(args.vehicles)]
    pilots = Autopilots.for_uavs(uavs, 5_000_000_000)
    pilots.started = True
    gcs = free_port()
    config = MavlinkConfig(select="all", target_host="127.0.0.1", base_port=gcs, gcs_port=gcs,
                           bind_host="127.0.0.1")
    endpoints = MavlinkEndpoints(pilots, config, [u.name for u in uavs])
    try:
        for _ in range(20):
            endpoints.poll()
        start = time.perf_counter()
        for _ in range(args.ticks):
            endpoints.poll()
        per_tick_ms = (time.perf_counter() - start) / args.ticks * 1e3
    finally:
        endpoints.close()
    print(f"{args.vehicles} idle MAVLink vehicles: {per_tick_ms:.3f} ms per poll")


if __name__ == "__main__":
    main()
