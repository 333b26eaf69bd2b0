"""Regenerate the benchmark table of benchmarks/README.md (and the README's summary of it).

    .venv/bin/python benchmarks/run.py [--sizes 100,1500,5000,10000] [--duration 10]

Each size runs `utsim bench` (the full pipeline: world, medium, one agent host and the
recorder as separate processes over zenoh, lockstep, 0.02 s physics step, periodic
broadcasts at 1 Hz, recording on) on the paper's third scenario at its density
(1,500 UAVs per km2), and the table between the markers below is rewritten.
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
README = HERE / "README.md"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def measure(uavs: int, duration: float) -> dict:
    out = subprocess.run([sys.executable, "-m", "utsim", "bench", "--uavs", str(uavs), "--duration", str(duration)],
                         capture_output=True, text=True, check=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(results: list[dict]) -> str:
    head = ("| UAVs | square side | sim s per wall s | wall ms per tick | peak memory, all processes | world ms/tick "
            "(sensing, collisions, publish) | messages/s | deliveries/s | MCAP per sim s |\n"
            "|---|---|---|---|---|---|---|---|---|\n")
    rows = []
    for r in results:
        s = r["stage_ms_per_tick"]
        ticks = r["sim_s"] / 0.02
        rows.append(f"| {r['uavs']:,} | {r['area_m'] / 1000:.2f} km | {r['realtime_factor']:.2f} | "
                    f"{r['wall_s'] * 1000 / ticks:.1f} | {r['peak_rss_mb_total']:,.0f} MB | "
                    f"{s.get('world.sensing', 0):.2f}, {s.get('world.collisions', 0):.2f}, "
                    f"{s.get('world.publish', 0):.2f} | {r['messages_per_s']:,.0f} | {r['deliveries_per_s']:,.0f} | "
                    f"{r['mcap_bytes_per_sim_s'] / 1e6:.2f} MB |")
    machine = results[0]["machine"] if results else ""
    day = datetime.date.today().isoformat()
    return head + "\n".join(rows) + f"\n\nMeasured {day} on {machine}, {results[0]['sim_s']:g} s of sim time each.\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1500,5000,10000")
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    results = []
    for n in (int(x) for x in args.sizes.split(",")):
        print(f"benchmarking {n} UAVs ...", file=sys.stderr)
        results.append(measure(n, args.duration))
        print(json.dumps(results[-1]), file=sys.stderr)
    text = README.read_text()
    block = f"{BEGIN}\n{table(results)}{END}"
    README.write_text(re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), block, text, flags=re.S))
    (HERE / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
