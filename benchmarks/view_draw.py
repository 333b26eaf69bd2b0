"""How long the live view's page takes to draw N UAVs, in headless Chromium.

    .venv/bin/python benchmarks/view_draw.py [--uavs 10000] [--seconds 5] [--json]

A `utsim view` of a generated fleet of N UAVs is fed StateFrames at 50 Hz (the run's own
rate at the 0.02 s period; the view sends the page at most its 10 Hz); the page is opened in
headless Chromium (Debian's chromium and chromium-driver, `make browser-tools`). After the
first full frame it measures for `--seconds`: frames the page received per second, and its
draw time (the page's own moving average of one draw, `utsimView.drawMs()`), sampled every
0.1 s: median and worst. With --json the last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the page harness: tests/helpers

from helpers import browser

from utsim.messages import AIRBORNE, POWERED, StateFrame
from utsim.scenario import dumps
from utsim.scenario.generate import random_scenario

STEP_NS = 20_000_000


def measure(uavs: int, seconds: float) -> dict[str, Any]:
    scenario = random_scenario(uavs, 1000.0, 50.0, 3)
    rng = np.random.default_rng(0)
    frame = StateFrame(tick=0, sim_time_ns=0, step_ns=STEP_NS, lockstep=True, answered=(),
                       ids=np.arange(1, uavs + 1, dtype=np.uint32),
                       position=rng.uniform(-500, 500, (uavs, 3)).astype(np.float32),
                       velocity=rng.uniform(-5, 5, (uavs, 3)).astype(np.float32),
                       status=np.full(uavs, POWERED | AIRBORNE, np.uint32), battery=np.ones(uavs, np.float32))

    def fly(frame: StateFrame) -> None:
        frame.position[:, :2] += frame.velocity[:, :2] * 0.02

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fleet.xml"
        path.write_bytes(dumps(scenario))
        with browser.fed_page(path, frame, fly, run_id=f"view-draw-{uavs}") as driver:
            return _measured(driver, uavs, seconds)


def _measured(driver: Any, uavs: int, seconds: float) -> dict[str, Any]:
    view = "window.utsimView"
    deadline = time.monotonic() + 60
    while not driver.execute_script(f"const f = {view}.lastFrame(); return f && f.n === {uavs}"):
        if time.monotonic() > deadline:
            raise RuntimeError("the page never drew a full frame")
        time.sleep(0.1)
    first, started = driver.execute_script(f"return {view}.received()"), time.monotonic()
    draws = []
    while time.monotonic() - started < seconds:
        time.sleep(0.1)
        draws.append(float(driver.execute_script(f"return {view}.drawMs()")))
    received = driver.execute_script(f"return {view}.received()") - first
    return {"uavs": uavs, "seconds": seconds, "frames_per_s": round(received / (time.monotonic() - started), 2),
            "draw_ms_median": round(statistics.median(draws), 1), "draw_ms_max": round(max(draws), 1),
            "markers": int(driver.execute_script(f"return {view}.drawnMarkers()"))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=int, default=10_000)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures = measure(args.uavs, args.seconds)
    print(f"{figures['uavs']} UAVs: {figures['frames_per_s']} frames/s to the page, one draw "
          f"{figures['draw_ms_median']} ms (median; worst {figures['draw_ms_max']} ms), {figures['markers']} markers")
    if args.json:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
