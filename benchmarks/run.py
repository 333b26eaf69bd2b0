"""Regenerate the benchmark tables of benchmarks/README.md and README.md (and results.json).

    .venv/bin/python benchmarks/run.py [--sizes 100,1500,5000,10000] [--duration 10] [--no-bluesky]

The paper's first and second scenarios run whole (`utsim bench --scenario`: the wall time of
the whole `utsim run`, start-up and summary included, and sim s per wall s while ticking).
Each fleet size runs `utsim bench --uavs N` (world, medium, one agent host and the recorder
as separate processes over zenoh, lockstep, 0.02 s physics step, 0.1 s control period,
periodic broadcasts at 1 Hz, recording on) on the paper's third scenario at its density
(1,500 UAVs per km2), and, in the same invocation and on the same machine, BlueSky with the
same number of aircraft in the same square (benchmarks/bluesky_peer.py: detached, 0.05 s step,
with and without its conflict detection), so each row gives UTSim's ratio to it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from bluesky_peer import BlueskyError  # noqa: E402
from bluesky_peer import measure as bluesky_measure  # noqa: E402

READMES = (HERE / "README.md", ROOT / "README.md")
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"
PAPER = (("first (`make demo`)", ROOT / "scenarios" / "paper" / "basic.xml", "at least 30 sim s per wall s"),
         ("second", ROOT / "scenarios" / "paper" / "periodic.xml", "whole run under 60 s"))
TARGETS = {1500: "at least 15, at most 2 GB", 10000: "at least 3, at most 6 GB"}


def utsim_bench(*args: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "utsim", "bench", *args], capture_output=True, text=True,
                         check=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def paper_table(results: list[tuple[str, str, dict]]) -> str:
    rows = ["| paper scenario | UAVs | sim time | whole `utsim run` | sim s per wall s while ticking | target |",
            "|---|---|---|---|---|---|"]
    for name, target, r in results:
        rows.append(f"| {name} | {r['uavs']} | {r['sim_s']:,.1f} s | {r['wall_s_with_startup']:.1f} s | "
                    f"{r['realtime_factor']:.1f} | {target} |")
    return "\n".join(rows) + "\n"


def fleet_table(results: list[tuple[dict, dict | None, dict | None]]) -> str:
    rows = ["| UAVs | square side | sim s per wall s | wall ms per 0.1 s tick | peak memory, all processes | "
            "BlueSky, no conflict detection | BlueSky, conflict detection | UTSim against BlueSky (without, with) | "
            "target |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r, plain, asas in results:
        ticks = r["ticks"] or 1

        def ratio(peer: dict | None) -> str:
            return f"{r['realtime_factor'] / peer['realtime_factor']:.2f}" if peer else "n/a"

        def rate(peer: dict | None) -> str:
            return f"{peer['realtime_factor']:.2f}" if peer else "n/a"

        rows.append(f"| {r['uavs']:,} | {r['area_m'] / 1000:.2f} km | {r['realtime_factor']:.2f} | "
                    f"{r['wall_s'] * 1000 / ticks:.1f} | {r['peak_rss_mb_total']:,.0f} MB | {rate(plain)} | "
                    f"{rate(asas)} | {ratio(plain)}, {ratio(asas)} | {TARGETS.get(r['uavs'], '')} |")
    return "\n".join(rows) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1500,5000,10000")
    parser.add_argument("--duration", type=float, default=10.0, help="sim seconds per fleet size (default 10)")
    parser.add_argument("--no-bluesky", action="store_true", help="leave the BlueSky columns out")
    args = parser.parse_args()
    paper = []
    for name, path, target in PAPER:
        print(f"benchmarking the paper's {name} scenario ...", file=sys.stderr)
        paper.append((name, target, utsim_bench("--scenario", str(path))))
        print(json.dumps(paper[-1][2]), file=sys.stderr)
    fleets = []
    for n in (int(x) for x in args.sizes.split(",")):
        print(f"benchmarking {n} UAVs ...", file=sys.stderr)
        ours = utsim_bench("--uavs", str(n), "--duration", str(args.duration))
        peers: list[dict | None] = [None, None]
        if not args.no_bluesky:
            for k, asas in enumerate((False, True)):
                try:
                    peers[k] = bluesky_measure(n, args.duration, asas)
                except BlueskyError as exc:
                    print(f"BlueSky, {n} aircraft: {exc}", file=sys.stderr)
        fleets.append((ours, peers[0], peers[1]))
        print(json.dumps(fleets[-1]), file=sys.stderr)
    machine = fleets[0][0]["machine"] if fleets else paper[0][2]["machine"]
    day = datetime.date.today().isoformat()
    note = (f"\nMeasured {day} on {machine}; fleets: {args.duration:g} s of sim time each; BlueSky "
            "(bluesky-simulator 1.1.1, OpenAP M600, 0.05 s step, conflict detection every 1 s, 50 m zone) "
            "run right after each UTSim case.\n")
    block = f"{BEGIN}\n{paper_table(paper)}\n{fleet_table(fleets)}{note}{END}"
    for readme in READMES:
        text = readme.read_text()
        readme.write_text(re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, text, flags=re.S))
    (HERE / "results.json").write_text(json.dumps({"paper": [r for _, _, r in paper],
                                                   "fleets": [list(f) for f in fleets]}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
