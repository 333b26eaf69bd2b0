"""MAVProxy (the real tool, if installed: `pip install utsim[gcs]`) flies a simulated vehicle.

It connects, fetches the parameters, sets one, arms, takes off, uploads a QGC WPL mission
with its `wp` module and flies it to a landing, all by typing its console commands.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import uav
from helpers.mavsim import Bench, until

from agents.core.params import SPECS
from utsim import geo
from utsim.geo import GeoOrigin

pytest.importorskip("MAVProxy", reason="MAVProxy is not installed (pip install '.[gcs]')")


def test_mavproxy_sets_a_parameter_arms_takes_off_and_flies_a_mission(tmp_path: Path) -> None:
    origin = GeoOrigin()
    lat, lon, _ = (float(v) for v in geo.enu_to_geodetic(origin, np.array([10.0, 5.0, 0.0])))
    mission = tmp_path / "mission.txt"
    mission.write_text("QGC WPL 110\n"
                       f"0\t1\t0\t16\t0\t0\t0\t0\t{origin.lat_deg:.7f}\t{origin.lon_deg:.7f}\t{origin.alt_m}\t1\n"
                       f"1\t0\t3\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t6\t1\n"
                       "2\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n")
    with Bench([uav(1, (0, 0, 0))]) as bench:
        proxy = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{bench.gcs_port}",
                                  "--nowait", "--default-modules=link,arm,mode,cmdlong,ftp,param,wp",
                                  f"--state-basedir={tmp_path}"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        assert proxy.stdin is not None and proxy.stdout is not None
        lines: list[tuple[float, str]] = []
        """What MAVProxy printed, with the monotonic time each line came."""

        def read(stream: object) -> None:
            for line in stream:  # type: ignore[attr-defined]
                lines.append((time.monotonic(), line))
        reader = threading.Thread(target=read, args=(proxy.stdout,), daemon=True)
        reader.start()

        def type_in(line: str) -> None:
            proxy.stdin.write(line + "\n")  # type: ignore[union-attr]
            proxy.stdin.flush()  # type: ignore[union-attr]
        try:
            until(lambda: bench.endpoints.counters()["received"] > 5, 30)
            type_in("param set MIS_TAKEOFF_ALT 4")
            until(lambda: bench.pilots.params.get(0, "MIS_TAKEOFF_ALT") == 4.0)
            type_in("arm throttle")
            until(lambda: bool(bench.pilots.nav.armed[0]))
            type_in("takeoff 4")  # relative, as for ArduPilot: PX4 (and UTSim) take MIS_TAKEOFF_ALT
            until(lambda: abs(bench.position()[2] - 4.0) < 0.3)
            type_in(f"wp load {mission}")
            until(lambda: len(bench.pilots.missions.items[0]) == 3)
            type_in("long MISSION_START")
            until(lambda: not bench.pilots.nav.armed[0], 40)
            assert np.allclose(bench.position(), (10, 5, 0), atol=0.15)
        finally:
            proxy.terminate()
            proxy.stdin.close()  # type: ignore[union-attr]
            proxy.wait(timeout=20)
            reader.join(10)
    output = "".join(line for _, line in lines)

    def first(text: str) -> float:
        return next(t for t, line in lines if text in line)
    # from seeing the vehicle to every parameter in under 3 s: no FTP attempt to wait out first
    assert first(f"Received {len(SPECS)} parameters") - first("Detected vehicle 1:1") < 3.0, output
    for line in ("Detected vehicle 1:1", f"Received {len(SPECS)} parameters", "COMPONENT_ARM_DISARM: ACCEPTED",
                 "NAV_TAKEOFF: ACCEPTED", "Got MISSION_ACK: TYPE_MISSION: ACCEPTED", "MISSION_START: ACCEPTED"):
        assert line in output, output
    assert "FTP: request timed out" not in output  # its parameter download over FTP is refused at once
