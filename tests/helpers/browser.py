"""The live view's page in headless Chromium, fed frames: what the view's tests and its draw benchmark open.

Needs Debian's chromium and chromium-driver (`make browser-tools`) and selenium (the test extra).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from utsim.keys import Keys
from utsim.messages import StateFrame
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session, publisher, sim_time_attachment
from viewer.config import ViewerConfig
from viewer.errors import ViewerError
from viewer.service import main as view_main

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")


def missing() -> list[str]:
    """What of Chromium and its driver this machine lacks."""
    return [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]


def chrome() -> Any:
    """Headless Chromium (a selenium WebDriver) at 1280 x 800, keeping the page's console log."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--no-first-run", "--disable-extensions",
                 "--window-size=1280,800"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)


@contextmanager
def fed_page(scenario_path: Path, frame: StateFrame, move: Callable[[StateFrame], None] = lambda frame: None,
             *, period_s: float = 0.02, max_rate_hz: float = 10.0, run_id: str | None = None) -> Iterator[Any]:
    """A view of the scenario at `scenario_path` on a thread of its own (loopback zenoh, a port of its own),
    fed `frame` every `period_s` (`move` changes it before each put, tick and sim time go on by themselves),
    and Chromium on its page; yields the driver. Everything is stopped on the way out."""
    keys = Keys(run_id or f"view-page-{free_port()}")
    endpoint = loopback_endpoint(free_port())
    session = open_session(ZenohOptions(listen=(endpoint,)))
    stop, ready = threading.Event(), threading.Event()
    urls: list[str] = []
    config = ViewerConfig(run_id=keys.run_id, port=0, max_rate_hz=max_rate_hz, scenario_path=str(scenario_path))

    def on_ready(url: str, _foxglove_port: int | None) -> None:
        urls.append(url)
        ready.set()

    failed: list[BaseException] = []

    def serve() -> None:
        try:
            view_main(config, ZenohOptions(connect=(endpoint,)), stop=stop, on_ready=on_ready)
        except BaseException as exc:  # handed to the caller's thread
            failed.append(exc)
            ready.set()

    viewer = threading.Thread(target=serve, name="view")

    def feed() -> None:
        pub = publisher(session, keys.state)
        while not stop.is_set():
            frame.tick += 1
            frame.sim_time_ns = frame.tick * frame.step_ns
            move(frame)
            pub.put(frame.encode(), attachment=sim_time_attachment(frame.sim_time_ns))
            time.sleep(period_s)
        pub.undeclare()

    feeder = threading.Thread(target=feed)
    driver = None
    viewer.start()
    try:
        if not ready.wait(30) or failed:
            raise ViewerError(f"the view did not start within 30 s{f': {failed[0]}' if failed else ''}") \
                from (failed[0] if failed else None)
        feeder.start()
        driver = chrome()
        driver.get(urls[0])
        yield driver
    finally:
        if driver is not None:
            driver.quit()
        stop.set()
        if feeder.is_alive():
            feeder.join(10)
        viewer.join(20)
        session.close()
    if viewer.is_alive():
        raise ViewerError("the view did not stop within 20 s")
    if failed:
        raise ViewerError(f"the view failed: {failed[0]}") from failed[0]
