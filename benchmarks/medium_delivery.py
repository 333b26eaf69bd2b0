"""Deliveries per second of the medium's per-tick function, at the paper's third-scenario density.

    .venv/bin/python benchmarks/medium_delivery.py --uavs 10000 --tx-range 50,100,200 \\
        [--fading disk|logDistance] [--slot-capacity K] [--hosts H] [--repeat R] [--json]

N UAVs spread over a square of side sqrt(N / 1500) km (1,500 per km2, as in the paper's
third scenario), at heights drawn uniformly from 30-60 m, all powered and airborne,
flown by H agent hosts (contiguous id blocks). In the 1 Hz broadcast tick every UAV
sends one MESSAGE_PERIODIC, built by the agents' own PeriodicBroadcaster, and the medium
decides the whole tick with ``medium.delivery.deliver``; the service then encodes one
DeliveryBatch per host and its MediumStep, which is timed separately. An idle tick (no
transmissions, the other 49 ticks of each second at the 0.02 s step) is timed too.

Per transmit range it prints: neighbours within range per UAV (mean), deliveries per
broadcast tick, ms per broadcast tick (deliver, encode; the best of the repetitions, the
medians are in the JSON), deliveries per wall second,
and the real-time margin 1 s / (broadcast tick + 49 idle ticks): above 1 the medium
keeps up with 1 Hz broadcasts at a 50 Hz tick. With --json the last line is one JSON
object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial import KDTree

from agents.comms.broadcast import PeriodicBroadcaster
from agents.core.airframes import Airframes
from cli.bench import at_least, machine
from medium.channel import Channel
from medium.delivery import HostMap, TickOutput, deliver, gather, tx_ranges_by_id
from medium.latency import Held
from utsim.messages import AIRBORNE, POWERED, AgentStep, StateFrame, Transmissions
from utsim.scenario import Scenario
from utsim.scenario.generate import density_area_m, random_scenario

DENSITY_PER_KM2 = 1500.0
ALTITUDE_BAND_M = (30.0, 60.0)
SPEED_MPS = 5.0
STEP_NS = 20_000_000
"""The 0.02 s physics step: 50 ticks per second."""
PERIOD_NS = 1_000_000_000
"""The 1 Hz periodic broadcast."""
IDLE_TICKS_PER_PERIOD = PERIOD_NS // STEP_NS - 1
MEDIUM_NAME = "medium"


@dataclasses.dataclass(frozen=True)
class Workload:
    """One broadcast tick of the fleet: the frame the medium sees and the transmissions it handles."""

    scenario: Scenario
    frame: StateFrame
    hosts: list[str]
    steps: list[AgentStep]
    """One AgentStep of the broadcast tick per host, carrying its UAVs' transmissions."""


def workload(uavs: int, hosts: int, tx_range_m: float, fading: str, slot_capacity: int, seed: int) -> Workload:
    """The broadcast tick of `uavs` UAVs at the third-scenario density, flown by `hosts` hosts."""
    side_m = density_area_m(uavs, DENSITY_PER_KM2)
    base = random_scenario(uavs, side_m, ALTITUDE_BAND_M[0], seed, SPEED_MPS, PERIOD_NS / 1e9)
    uav_type = dataclasses.replace(base.uav_types[0], tx_range_m=float(tx_range_m))
    scenario = dataclasses.replace(
        base, uavs=tuple(dataclasses.replace(u, type=uav_type) for u in base.uavs), uav_types=(uav_type,),
        radio=dataclasses.replace(base.radio, fading=fading, decode_rate_per_s=slot_capacity / (STEP_NS / 1e9)),
        step_s=STEP_NS / 1e9, control_period_s=STEP_NS / 1e9)

    rng = np.random.default_rng(seed)
    n = len(scenario.uavs)
    position = np.empty((n, 3))
    position[:, :2] = [u.position[:2] for u in scenario.uavs]
    position[:, 2] = rng.uniform(*ALTITUDE_BAND_M, n)
    heading = rng.uniform(0.0, 2 * np.pi, n)
    velocity = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], axis=1) * SPEED_MPS
    battery = rng.uniform(0.5, 1.0, n)
    ids = np.arange(1, n + 1, dtype=np.uint32)

    tick = PERIOD_NS // STEP_NS  # the first broadcast tick; the medium handles it on frame tick + 1
    names = [f"agents-{i}" for i in range(hosts)] if hosts > 1 else ["agents"]
    steps = []
    for name, rows in zip(names, np.array_split(np.arange(n), hosts), strict=True):
        fleet = Airframes.of([scenario.uavs[r] for r in rows])
        sent = PeriodicBroadcaster(fleet, PERIOD_NS).messages(
            np.ones(rows.size, bool), tick, tick * STEP_NS, position[rows], velocity[rows], battery[rows])
        steps.append(AgentStep(tick, name, ids[rows], np.zeros((rows.size, 3), np.float32),
                               np.full(rows.size, POWERED, np.uint32), battery[rows].astype(np.float32), sent))
    frame = StateFrame(tick + 1, (tick + 1) * STEP_NS, STEP_NS, True, tuple(f"agents/{h}" for h in names), ids,
                       position.astype(np.float32), velocity.astype(np.float32),
                       np.full(n, POWERED | AIRBORNE, np.uint32), battery.astype(np.float32))
    return Workload(scenario, frame, names, steps)


def _best_ms(samples: list[float]) -> float:
    """The fastest of the repetitions, ms: the least disturbed by other work on the machine."""
    return min(samples) * 1000.0


def _median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1000.0


def _timed(call: Callable[[], Any]) -> tuple[Any, float]:
    start = time.perf_counter()
    value = call()
    return value, time.perf_counter() - start


def _encode(out: TickOutput) -> int:
    """What the service publishes for a tick: every DeliveryBatch and the MediumStep, encoded; total bytes."""
    return sum(len(b.encode()) for b in out.batches.values()) + len(out.step.encode())


def measure(work: Workload, repeat: int, idle_repeat: int) -> dict[str, Any]:
    """Time `deliver` and the encoding of its output on the broadcast tick and on an idle tick."""
    scenario, frame = work.scenario, work.frame
    channel = Channel.for_scenario(scenario)
    tx_range_by_id = tx_ranges_by_id(scenario)
    host_map = HostMap()
    for step in work.steps:
        host_map.update(step)
    messages: Transmissions = gather(work.steps)

    deliver_s, encode_s = [], []
    out: TickOutput | None = None
    for _ in range(repeat):
        out, took = _timed(lambda: deliver(frame, MEDIUM_NAME, messages, work.hosts, tx_range_by_id, host_map,
                                           channel, Held()))
        deliver_s.append(took)
        wire_bytes, took = _timed(lambda: _encode(out))
        encode_s.append(took)
    assert out is not None
    deliveries = sum(int(b.receivers.size) for b in out.batches.values())

    idle = dataclasses.replace(frame, tick=frame.tick + 1, sim_time_ns=frame.sim_time_ns + STEP_NS)
    idle_s = []
    for _ in range(idle_repeat):
        _, took = _timed(lambda: _encode(deliver(idle, MEDIUM_NAME, Transmissions.empty(), work.hosts,
                                                 tx_range_by_id, host_map, channel, Held())))
        idle_s.append(took)

    tx = float(scenario.uavs[0].type.tx_range_m)
    pos = frame.position.astype(np.float64)
    within = KDTree(pos).query_ball_point(pos, r=tx, return_length=True) - 1
    deliver_ms, encode_ms, idle_ms = _best_ms(deliver_s), _best_ms(encode_s), _best_ms(idle_s)
    tick_ms = deliver_ms + encode_ms
    return {
        "tx_range_m": tx,
        "messages_per_tick": len(messages),
        "neighbours_per_uav": round(float(within.mean()), 2),
        "deliveries_per_tick": deliveries,
        "faded_per_tick": int(out.faded.sum()),
        "congested_per_tick": int(out.congested.sum()),
        "deliver_ms": round(deliver_ms, 2),
        "encode_ms": round(encode_ms, 2),
        "tick_ms": round(tick_ms, 2),
        "idle_tick_ms": round(idle_ms, 3),
        "deliver_ms_median": round(_median_ms(deliver_s), 2),
        "encode_ms_median": round(_median_ms(encode_s), 2),
        "wire_bytes_per_tick": wire_bytes,
        "deliveries_per_s": round(deliveries / (tick_ms / 1000.0)) if tick_ms else None,
        "realtime_margin": round(1000.0 / (tick_ms + IDLE_TICKS_PER_PERIOD * idle_ms), 3),
    }


def _ranges(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--tx-range {text!r}: expected metres separated by commas") from exc
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"--tx-range {text!r}: expected positive metres")
    return values


def table(results: list[dict[str, Any]]) -> str:
    head = ("tx range | neighbours/UAV | deliveries/tick | deliver ms | encode ms | idle tick ms | deliveries/s "
            "| real-time margin")
    rows = [f"{r['tx_range_m']:>6g} m | {r['neighbours_per_uav']:>14.1f} | {r['deliveries_per_tick']:>15,} | "
            f"{r['deliver_ms']:>10.1f} | {r['encode_ms']:>9.1f} | {r['idle_tick_ms']:>12.3f} | "
            f"{r['deliveries_per_s']:>12,} | {r['realtime_margin']:>16.2f}" for r in results]
    return "\n".join([head, *rows])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=at_least(2), default=10_000, metavar="N")
    parser.add_argument("--tx-range", type=_ranges, default=[50.0, 100.0, 200.0], metavar="M[,M...]")
    parser.add_argument("--fading", choices=("disk", "logDistance"), default="disk")
    parser.add_argument("--slot-capacity", type=at_least(0), default=0, metavar="K",
                        help="messages a receiver decodes per tick (0: no limit)")
    parser.add_argument("--hosts", type=at_least(1), default=1, metavar="H", help="agent hosts flying the fleet")
    parser.add_argument("--repeat", type=at_least(1), default=5, metavar="R", help="timed broadcast ticks per range")
    parser.add_argument("--idle-repeat", type=at_least(1), default=50, metavar="R", help="timed idle ticks per range")
    parser.add_argument("--seed", type=at_least(0), default=1)
    parser.add_argument("--save-positions", default=None, metavar="PATH",
                        help="also write the (N, 3) frame positions, metres, as .npy")
    parser.add_argument("--json", action="store_true", help="end with one JSON object of the figures")
    args = parser.parse_args(argv)
    if args.hosts > args.uavs:
        parser.error(f"--hosts {args.hosts} is more than --uavs {args.uavs}")

    where = machine()
    side_m = density_area_m(args.uavs, DENSITY_PER_KM2)
    print(f"{args.uavs:,} UAVs in a {side_m / 1000:.2f} km square at {ALTITUDE_BAND_M[0]:g}-{ALTITUDE_BAND_M[1]:g} m, "
          f"{args.hosts} host(s), fading {args.fading}, slot capacity {args.slot_capacity or 'unlimited'}, "
          f"best of {args.repeat} broadcast ticks; {where}", flush=True)
    load_before = os.getloadavg()[0]
    results = []
    for tx in args.tx_range:
        work = workload(args.uavs, args.hosts, tx, args.fading, args.slot_capacity, args.seed)
        if args.save_positions and not results:
            np.save(args.save_positions, work.frame.position)
        results.append(measure(work, args.repeat, args.idle_repeat))
    print(table(results))
    load = max(load_before, os.getloadavg()[0])
    print(f"load average (1 min) up to {load:.2f} on {os.cpu_count()} cores while measuring")
    if args.json:
        print(json.dumps({"uavs": args.uavs, "side_m": round(side_m, 1), "hosts": args.hosts, "fading": args.fading,
                          "slot_capacity": args.slot_capacity, "repeat": args.repeat, "seed": args.seed,
                          "machine": where, "load_average_1min": round(load, 2), "ranges": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
