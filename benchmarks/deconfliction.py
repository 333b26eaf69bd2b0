"""Strategic deconfliction of many operational intents (uspace.deconfliction), no network.

    .venv/bin/python benchmarks/deconfliction.py [--intents 5000] [--side-m 5000] [--json]

N delivery flights in a square city of side S: each from a random depot point to a random
destination and back, 40 to 60 m up at 10 m/s, asking to start at a random time in the first
hour, with 10 m horizontal, 5 m vertical and 5 s time buffers and an hour of latest start. They
are submitted in start order to one Authority, as a U-space service would take them; the time
to decide all, per intent, and how many were approved as asked, delayed (and by how much) or
rejected.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cli.bench import machine
from uspace.deconfliction import Authority, intent_of_legs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--intents", type=int, default=5000)
    parser.add_argument("--side-m", type=float, default=5000.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    n, side = args.intents, args.side_m
    starts = np.sort(rng.uniform(0.0, 3600.0, n))
    intents = []
    for k in range(n):
        depot, there = rng.uniform(0, side, 2), rng.uniform(0, side, 2)
        z = rng.uniform(40.0, 60.0)
        points = np.array([[*depot, z], [*there, z], [*depot, z]])
        intents.append(intent_of_legs(f"flight {k}", points, 10.0, float(starts[k]), 10.0, 5.0, 5.0,
                                      latest_start_s=float(starts[k]) + 3600.0))
    authority = Authority()
    began = time.perf_counter()
    decisions = [authority.decide(intent) for intent in intents]
    wall = time.perf_counter() - began
    delays = np.array([d.delay_s for d in decisions if d.approved])
    result = {
        "intents": n, "volumes": sum(len(i.volumes) for i in intents), "side_m": side, "wall_s": round(wall, 3),
        "ms_per_intent": round(wall / n * 1000, 3), "as_asked": int((delays == 0).sum()),
        "delayed": int((delays > 0).sum()), "rejected": sum(not d.approved for d in decisions),
        "mean_delay_s": round(float(delays[delays > 0].mean()), 1) if (delays > 0).any() else 0.0,
        "machine": machine(),
    }
    print(f"{n} intents ({result['volumes']} volumes) in a {side:g} m square: {wall:.2f} s, "
          f"{result['ms_per_intent']} ms per intent; {result['as_asked']} as asked, {result['delayed']} delayed "
          f"(mean {result['mean_delay_s']} s), {result['rejected']} rejected ({result['machine']})")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
