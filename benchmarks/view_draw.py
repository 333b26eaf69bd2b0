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
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from utsim.keys import Keys
from utsim.messages import AIRBORNE, POWERED, StateFrame
from utsim.scenario import dumps
from utsim.scenario.generate import random_scenario
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session, publisher, sim_time_attachment
from viewer.config import ViewerConfig
from viewer.service import main as view_main

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
STEP_NS = 20_000_000


def _chrome() -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-extensions", "--window-size=1280,800"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)


def measure(uavs: int, seconds: float) -> dict[str, Any]:
    scenario = random_scenario(uavs, 1000.0, 50.0, 3)
    rng = np.random.default_rng(0)
    frame = StateFrame(tick=0, sim_time_ns=0, step_ns=STEP_NS, lockstep=True, answered=(),
                       ids=np.arange(1, uavs + 1, dtype=np.uint32),
                       position=rng.uniform(-500, 500, (uavs, 3)).astype(np.float32),
                       velocity=rng.uniform(-5, 5, (uavs, 3)).astype(np.float32),
                       status=np.full(uavs, POWERED | AIRBORNE, np.uint32), battery=np.ones(uavs, np.float32))
    folder = tempfile.TemporaryDirectory()
    path = Path(folder.name) / "fleet.xml"
    path.write_bytes(dumps(scenario))
    keys = Keys(f"view-draw-{uavs}")
    endpoint = loopback_endpoint(free_port())
    session = open_session(ZenohOptions(listen=(endpoint,)))
    stop, ready = threading.Event(), threading.Event()
    urls: list[str] = []
    config = ViewerConfig(run_id=keys.run_id, port=0, max_rate_hz=10.0, scenario_path=str(path))
    viewer = threading.Thread(target=view_main, args=(config, ZenohOptions(connect=(endpoint,))),
                              kwargs={"stop": stop, "on_ready": lambda url, _: (urls.append(url), ready.set())})

    def feed() -> None:
        pub = publisher(session, keys.state)
        while not stop.is_set():
            frame.tick += 1
            frame.sim_time_ns = frame.tick * STEP_NS
            frame.position[:, :2] += frame.velocity[:, :2] * 0.02
            pub.put(frame.encode(), attachment=sim_time_attachment(frame.sim_time_ns))
            time.sleep(0.02)
        pub.undeclare()

    feeder = threading.Thread(target=feed)
    driver = None
    viewer.start()
    try:
        if not ready.wait(30):
            raise RuntimeError("the view did not start")
        feeder.start()
        driver = _chrome()
        driver.get(urls[0])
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
    finally:
        if driver is not None:
            driver.quit()
        stop.set()
        if feeder.is_alive():
            feeder.join(10)
        viewer.join(20)
        session.close()
        folder.cleanup()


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
