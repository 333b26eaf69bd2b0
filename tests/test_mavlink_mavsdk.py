"""MAVSDK (the real tool) flies a simulated vehicle: connect, health, params, arm, takeoff, goto, orbit, mission,
hold, RTL."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import uav
from helpers.mavsim import Bench

from utsim import geo
from utsim.geo import GeoOrigin

pytest.importorskip("mavsdk", reason="mavsdk-python is not installed")

SCRIPT = Path(__file__).with_name("mavsdk_gcs.py")


def test_mavsdk_arms_takes_off_goes_to_a_point_and_returns() -> None:
    with Bench([uav(1, (0, 0, 0))]) as bench:
        target = np.array([15.0, -10.0, 12.0])
        lat, lon, alt = (float(v) for v in geo.enu_to_geodetic(GeoOrigin(), target))
        wp_lat, wp_lon, _ = (float(v) for v in geo.enu_to_geodetic(GeoOrigin(), np.array([-10.0, 10.0, 10.0])))
        gcs = subprocess.run([sys.executable, str(SCRIPT), str(bench.gcs_port), repr(lat), repr(lon), repr(alt),
                              repr(wp_lat), repr(wp_lon)],
                             capture_output=True, text=True, timeout=150)
        steps = {s["step"]: s for s in (json.loads(line) for line in gcs.stdout.splitlines() if line.startswith("{"))}
        assert "done" in steps, gcs.stdout + gcs.stderr[-3000:]
        for step in ("connected", "health", "params_set", "arm", "takeoff", "goto", "orbit", "mission_download",
                     "mission", "hold", "rtl"):
            assert steps[step]["ok"], (step, gcs.stdout)
        # the parameters PX4 setup scripts set are taken; one the vehicle does not have is refused at once (PX4's
        # PARAM_ERROR), not after MAVSDK's timeout
        assert steps["params_set"]["seconds"] < 3.0
        assert steps["param_unknown"]["result"] != "TIMEOUT" and steps["param_unknown"]["seconds"] < 1.5, gcs.stdout
        # MAVSDK's do_orbit: Orbit is POSCTL's sub mode, so MAVSDK shows POSCTL; the vehicle is on the 6 m circle
        assert abs(steps["orbit"]["away_m"] - 6.0) < 1.5, gcs.stdout
        assert steps["flight_mode"]["mode"] == "HOLD"
        assert np.linalg.norm(bench.position()[:2]) < 0.2
