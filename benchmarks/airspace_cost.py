"""What the airspace costs per tick: the same city run without its no-fly zones, with them (the vehicles' fences,
the world's zone monitor), and with them and its U-space service.

    .venv/bin/python benchmarks/airspace_cost.py --uavs N [--until S] [--departures S] [--area M]
        [--out DIR] [--json]

Makes `utsim generate city --uavs N` (departures over `--departures` seconds, so that most of
the fleet flies at once) in three versions: without zones or U-space (its layers and corridors
kept), with its zones, with its zones and its U-space service; runs each with `utsim run
--until S` into DIR, then replays each recording into the services' own code
(benchmarks/services.py: agents, world, and the U-space service) and prints the milliseconds
per tick side by side. Bare against zones is what the fences (agents) and the zone monitor
(world) cost; the uspace row is the service itself (with it, flights wait for their start, so
fewer fly in the same seconds and the agents' and world's figures are of another traffic).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import services

from cli.bench import at_least, machine
from utsim.scenario import dumps
from utsim.scenario.city import city_scenario


def run(scenario_path: Path, out: Path, until_s: float) -> Path:
    done = subprocess.run([sys.executable, "-m", "utsim", "run", str(scenario_path), "--out", str(out), "--until",
                           f"{until_s:g}", "--force"], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"utsim run {scenario_path} failed:\n{done.stderr[-2000:]}")
    return out / "run.mcap"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--uavs", type=at_least(1), required=True)
    parser.add_argument("--until", type=float, default=60.0, metavar="S", help="sim seconds of each run (default 60)")
    parser.add_argument("--departures", type=float, default=20.0, metavar="S",
                        help="departures spread over this long (default 20)")
    parser.add_argument("--area", type=float, default=None, metavar="M",
                        help="the city's side (default: 2000 m, wider for more than 2,000 UAVs)")
    parser.add_argument("--out", default=None, metavar="DIR", help="keep the scenarios and runs here")
    parser.add_argument("--json", action="store_true", help="one JSON object on the last line")
    args = parser.parse_args(argv)
    area = args.area or (2000.0 if args.uavs <= 2000 else 4000.0)
    folder = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="utsim-airspace-"))
    folder.mkdir(parents=True, exist_ok=True)
    city = city_scenario(args.uavs, 1, area, 8 if area <= 2000 else 16, args.departures)
    versions = {"bare": replace(city, airspace=replace(city.airspace, zones=(), uspace=None)),
                "zones": replace(city, airspace=replace(city.airspace, uspace=None)), "uspace": city}
    figures: dict[str, dict[str, float]] = {}
    for label, scenario in versions.items():
        path = folder / f"city-{label}.xml"
        path.write_bytes(dumps(scenario))
        inputs = services.load(str(run(path, folder / label, args.until)))
        skip = min(50, len(inputs.frames) // 2)
        figures[label] = {}
        for name in ("agents", "world", "uspace"):
            if name == "uspace" and label != "uspace":
                continue
            figures[label][name] = round(services.measure(services.SERVICES[name](inputs), skip, 3).ms_per_tick, 3)
    print(f"{args.uavs} UAVs, {args.until:g} s, {machine()}: ms per tick, bare / zones / zones and U-space")
    for name in ("agents", "world", "uspace"):
        cells = [f"{figures[v][name]:8.3f}" if name in figures[v] else "       -" for v in versions]
        print(f"  {name:7s} " + " / ".join(cells))
    if args.json:
        print(json.dumps({"uavs": args.uavs, "until_s": args.until, "machine": machine(), "ms_per_tick": figures}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
