"""The paper's third scenario: the UAV collision size that reproduces its two stated points.

    .venv/bin/python benchmarks/paper3.py fit [--seeds 20] [--sizes 0.5:6:0.25] [--refine 0.02] [--json FILE]
    .venv/bin/python benchmarks/paper3.py curve [--uavs 20,40,...] [--size M] [--seeds 20] [--json FILE]
    .venv/bin/python benchmarks/paper3.py compare SWEEP_DIR [--json FILE]

The paper does not give its UAVs' size (its Unity drone prefab's collider), and the share
of UAVs that collide is set by it. Its text states two points: half of 200 UAVs collided,
and "slightly less than 600" of 750 (78%). `fit` finds the size across (twice the collision
radius) that comes closest to both:

1. For every seed the scenarios are generated exactly as `utsim generate paper3` writes
   them (starts spaced for each size).
2. Each UAV flies its straight line at its cruise speed from t = 0 and stays at its target;
   two UAVs collide when their centres first come closer than the size, the world's test
   between two collision spheres; both then leave the sky (what they would have hit later
   does not count), as the world removes collided UAVs. The first contact of every pair is
   solved exactly (the relative motion is linear between the two arrival times), and the
   contacts are taken in time order.
3. The fitted size minimises the sum of the squared residuals (model - paper, percentage
   points) of the seeds' mean at the two points: over a grid of sizes, then in finer steps
   around the best.

What the full simulator adds (acceleration from rest, the inner loop, the tick) moves its
collided percentage by a few points at most; `utsim sweep --preset paper3` measures it
(docs/paper3.md has both). `curve` gives the model's percentage over the paper's fleet list;
`compare` puts the model beside every run of a `utsim sweep` (on the very scenarios it ran).
With --json the last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import KDTree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from utsim.scenario.actions import Move, SetSpeed
from utsim.scenario.generate import PAPER3_AREA_M, PAPER3_FLEETS, PAPER3_POINTS, PAPER3_UAV_SIZE_M, paper3_scenario
from utsim.scenario.model import Scenario


@dataclass(frozen=True)
class Flights:
    """Straight flights from t = 0: start (N, 2), velocity (N, 2) m/s, arrival (N,) s, then still."""

    start: np.ndarray
    velocity: np.ndarray
    arrival_s: np.ndarray

    @classmethod
    def of(cls, scenario: Scenario) -> Flights:
        start, target, speed = [], [], []
        for uav in scenario.uavs:
            start.append(uav.position[:2])
            target.append(next(a.target for a in uav.actions if isinstance(a, Move))[:2])
            speed.append(next(a.speed_mps for a in uav.actions if isinstance(a, SetSpeed)))
        p, q, v = np.asarray(start), np.asarray(target), np.asarray(speed)
        length = np.linalg.norm(q - p, axis=1)
        arrival = length / v
        velocity = np.divide(q - p, arrival[:, None], out=np.zeros_like(p), where=arrival[:, None] > 0)
        return cls(p, velocity, arrival)

    def at(self, t_s: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return self.start[rows] + self.velocity[rows] * np.minimum(t_s, self.arrival_s[rows])[:, None]


def _first_entry(a: np.ndarray, b: np.ndarray, length_s: np.ndarray, size_m: float) -> np.ndarray:
    """Per row, the first s in [0, length] with |a + b s| < size (inf: none): a, b (P, 2)."""
    bb = np.einsum("pi,pi->p", b, b)
    ab = np.einsum("pi,pi->p", a, b)
    aa = np.einsum("pi,pi->p", a, a) - size_m * size_m
    disc = ab * ab - bb * aa
    with np.errstate(divide="ignore", invalid="ignore"):
        root = (-ab - np.sqrt(np.maximum(disc, 0.0))) / bb
    entry = np.where((disc > 0) & (bb > 0) & (root >= 0) & (root <= length_s), root, np.inf)
    return np.where(aa < 0, 0.0, entry)


def first_contacts(flights: Flights, size_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, a, b) of every pair's first contact at `size_m`, in time order."""
    reach = flights.velocity * flights.arrival_s[:, None]
    # a pair can touch only if its two paths' boxes, grown by the size, overlap: pairs of path midpoints
    # closer than half the two lengths plus the size
    mid = flights.start + reach / 2
    half = np.linalg.norm(reach, axis=1) / 2
    pairs = KDTree(mid).query_pairs(2 * float(half.max()) + size_m, output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    near = np.linalg.norm(mid[a] - mid[b], axis=1) < half[a] + half[b] + size_m
    a, b = a[near], b[near]
    first_s = np.minimum(flights.arrival_s[a], flights.arrival_s[b])
    last_s = np.maximum(flights.arrival_s[a], flights.arrival_s[b])
    rel0 = flights.start[a] - flights.start[b]
    t = _first_entry(rel0, flights.velocity[a] - flights.velocity[b], first_s, size_m)
    # after the first arrival one of the two is still: the other moves on alone
    rel1 = flights.at(first_s, a) - flights.at(first_s, b)
    moving = np.where((flights.arrival_s[a] > first_s)[:, None], flights.velocity[a], -flights.velocity[b])
    later = first_s + _first_entry(rel1, moving, last_s - first_s, size_m)
    t = np.where(np.isfinite(t), t, later)
    hit = np.isfinite(t)
    order = np.lexsort((b[hit], a[hit], t[hit]))
    return t[hit][order], a[hit][order], b[hit][order]


def collided(flights: Flights, size_m: float) -> int:
    """UAVs that collide: contacts in time order, each counting only while both UAVs are still in the sky."""
    _, a, b = first_contacts(flights, size_m)
    gone = np.zeros(flights.start.shape[0], bool)
    for i, j in zip(a.tolist(), b.tolist()):
        if not gone[i] and not gone[j]:
            gone[i] = gone[j] = True
    return int(gone.sum())


def percent_collided(uavs: int, seeds: Sequence[int], size_m: float, area_m: float = PAPER3_AREA_M) -> list[float]:
    """The model's collided percentage for each seed of the generated scenario at `size_m`."""
    return [100.0 * collided(Flights.of(paper3_scenario(uavs, seed, size_m, area_m)), size_m) / uavs
            for seed in seeds]


def _mean_percent(n: int, seeds: Sequence[int], size_m: float, area_m: float) -> float:
    return float(np.mean(percent_collided(n, seeds, size_m, area_m)))


def fit(points: dict[int, float], seeds: Sequence[int], sizes: np.ndarray, refine_m: float = 0.02,
        area_m: float = PAPER3_AREA_M) -> dict[str, object]:
    """The size whose seed-mean percentages come closest (least squares) to `points`.

    Searched over `sizes`, then in steps of `refine_m` within one step of `sizes` around the best.
    """
    def table(grid: np.ndarray) -> dict[int, np.ndarray]:
        return {n: np.array([_mean_percent(n, seeds, float(size), area_m) for size in grid]) for n in points}

    def best(grid: np.ndarray, percent: dict[int, np.ndarray]) -> int:
        return int(np.argmin(np.sum([(percent[n] - p) ** 2 for n, p in points.items()], axis=0)))

    coarse = table(sizes)
    at = best(sizes, coarse)
    step = float(sizes[1] - sizes[0]) if sizes.size > 1 else refine_m
    fine_sizes = np.round(np.arange(max(sizes[at] - step, refine_m), sizes[at] + step + refine_m / 2, refine_m), 6)
    fine = table(fine_sizes)
    at_fine = best(fine_sizes, fine)
    size = round(float(fine_sizes[at_fine]), 4)
    spread = {n: percent_collided(n, seeds, size, area_m) for n in points}
    return {"points": {str(n): p for n, p in points.items()}, "seeds": list(seeds), "area_m": area_m,
            "sizes_m": [round(float(s), 4) for s in sizes],
            "percent_by_size": {str(n): [round(float(v), 2) for v in coarse[n]] for n in points},
            "fitted_size_m": size,
            "fitted_percent": {str(n): round(float(fine[n][at_fine]), 2) for n in points},
            "fitted_range": {str(n): [round(min(v), 2), round(max(v), 2)] for n, v in spread.items()},
            "residual_points": {str(n): round(float(fine[n][at_fine]) - p, 2) for n, p in points.items()}}


def compare(sweep_dir: Path) -> dict[str, object]:
    """Each run of a `utsim sweep` (its sweep.csv and scenario.xml) beside the model on the same scenario."""
    import csv

    from utsim.scenario import load

    runs = []
    with open(sweep_dir / "sweep.csv", newline="") as stream:
        for row in csv.DictReader(stream):
            scenario = load(sweep_dir / "runs" / f"n{row['uavs']}-{row['avoid']}-s{row['seed']}" / "scenario.xml")
            size = 2 * scenario.uavs[0].type.radius_m
            runs.append({"uavs": int(row["uavs"]), "seed": int(row["seed"]), "collided": int(row["collided"]),
                         "model": collided(Flights.of(scenario), size)})
    differences = [r["collided"] - r["model"] for r in runs]
    return {"runs": runs, "largest_difference": max(map(abs, differences), default=0),
            "mean_difference": round(float(np.mean(differences)), 2) if differences else 0.0}


def _sizes(text: str) -> np.ndarray:
    low, high, step = (float(v) for v in text.split(":"))
    return np.round(np.arange(low, high + step / 2, step), 6)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fit", help="the size that reproduces the paper's stated points")
    f.add_argument("--points", default=",".join(f"{n}:{p:g}" for n, p in PAPER3_POINTS.items()),
                   metavar="N:PERCENT,...", help="the points to fit (default: the paper's)")
    f.add_argument("--sizes", default="0.5:6:0.25", metavar="LOW:HIGH:STEP", help="sizes across to try (m)")
    f.add_argument("--refine", type=float, default=0.02, metavar="M",
                   help="then steps of this size around the best (default 0.02)")
    c = sub.add_parser("curve", help="the model's collided percentage over fleet sizes at one size")
    c.add_argument("--uavs", default=",".join(map(str, PAPER3_FLEETS)), metavar="N1,N2,...")
    c.add_argument("--size", type=float, default=PAPER3_UAV_SIZE_M, metavar="M")
    for p in (f, c):
        p.add_argument("--seeds", type=int, default=20, metavar="K", help="seeds 1..K (default 20)")
        p.add_argument("--area", type=float, default=PAPER3_AREA_M, metavar="M", help="side of the square")
        p.add_argument("--json", default=None, metavar="FILE", help="also write the figures to FILE")
    m = sub.add_parser("compare", help="the model beside every run of a utsim sweep folder")
    m.add_argument("sweep", metavar="SWEEP_DIR")
    m.add_argument("--json", default=None, metavar="FILE", help="also write the figures to FILE")
    args = parser.parse_args(argv)
    if args.command == "compare":
        result = compare(Path(args.sweep))
        for row in result["runs"]:  # type: ignore[union-attr]
            print(f"N={row['uavs']} seed {row['seed']}: simulator {row['collided']}, model {row['model']} "
                  f"({row['collided'] - row['model']:+d})")
        print(f"largest difference: {result['largest_difference']} UAVs")
    else:
        seeds = list(range(1, args.seeds + 1))
    if args.command == "fit":
        points = {int(n): float(p) for n, p in (item.split(":") for item in args.points.split(","))}
        result = fit(points, seeds, _sizes(args.sizes), args.refine, args.area)
        for n, p in points.items():
            print(f"N={n}: paper {p:g}%, model {result['fitted_percent'][str(n)]:g}% "  # type: ignore[index]
                  f"(seeds {result['fitted_range'][str(n)]}, residual "  # type: ignore[index]
                  f"{result['residual_points'][str(n)]:+g})")  # type: ignore[index]
        print(f"fitted size across: {result['fitted_size_m']} m")
    elif args.command == "curve":
        uavs = [int(v) for v in args.uavs.split(",")]
        by_n = {n: percent_collided(n, seeds, args.size, args.area) for n in uavs}
        result = {"size_m": args.size, "seeds": seeds, "area_m": args.area,
                  "percent": {str(n): round(float(np.mean(v)), 2) for n, v in by_n.items()},
                  "range": {str(n): [round(min(v), 2), round(max(v), 2)] for n, v in by_n.items()}}
        for n, v in by_n.items():
            print(f"N={n}: {np.mean(v):.1f}% ({min(v):.1f}-{max(v):.1f})")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
