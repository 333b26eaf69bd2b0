"""What one zenoh sample costs a UTSim process, in CPU, on this machine: the transport's floor.

    .venv/bin/python benchmarks/transport.py [--sizes 1000,20000,70000,470000]
        [--subscribers 3] [--samples 400] [--period-ms 10] [--json]

A tick of the pipeline is a handful of samples: the world's StateFrame (to the agents,
the medium and the recorder), its events, each agent host's AgentStep, the medium's
deliveries and its MediumStep. Each costs its publisher a `put` and each subscriber a
receive, whatever the services do with it. This measures those two costs alone: one
publisher process and `--subscribers` subscriber processes on loopback, set up as the
services are (peer mode, multicast scouting off, zenoh's runtimes on one thread, a
reliable blocking publisher, a callback that hands the payload's bytes to the main
thread through a queue), one sample every `--period-ms` like a tick's, and the CPU time
(user and system, all threads) of each process divided by the samples.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import resource
import subprocess
import sys
import time
from importlib.metadata import version

from cli.bench import at_least, machine
from utsim import zconfig

KEY = "utsim-transport-bench/sample"
SETTLE_S = 2.0
"""How long the publisher waits for its subscribers to connect before it starts."""


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def publish(endpoint: str, size: int, samples: int, period_s: float) -> float:
    """CPU ms per put of a `size`-byte payload, one every `period_s`."""
    session = zconfig.open_session(zconfig.ZenohOptions(listen=(endpoint,)))
    try:
        publisher = zconfig.publisher(session, KEY)
        time.sleep(SETTLE_S)
        payload = os.urandom(size)
        start = cpu_s()
        for _ in range(samples):
            publisher.put(payload, attachment=zconfig.sim_time_attachment(0))
            time.sleep(period_s)
        return (cpu_s() - start) / samples * 1e3
    finally:
        session.close()


def subscribe(endpoint: str, samples: int) -> float:
    """CPU ms per sample received (callback, queue, main thread), from the first sample on."""
    session = zconfig.open_session(zconfig.ZenohOptions(connect=(endpoint,)))
    try:
        inbox: queue.Queue[bytes] = queue.Queue()
        subscriber = session.declare_subscriber(KEY, lambda sample: inbox.put(sample.payload.to_bytes()))
        inbox.get()
        start = cpu_s()
        for _ in range(samples - 1):
            inbox.get()
        cost = (cpu_s() - start) / (samples - 1) * 1e3
        subscriber.undeclare()
        return cost
    finally:
        session.close()


def measure(size: int, subscribers: int, samples: int, period_ms: float) -> dict[str, float]:
    endpoint = zconfig.loopback_endpoint(zconfig.free_port())
    env = dict(os.environ)
    env.setdefault("ZENOH_RUNTIME", zconfig.SERVICE_RUNTIME)
    me = [sys.executable, __file__, "--role"]
    common = ["--endpoint", endpoint, "--samples", str(samples), "--period-ms", str(period_ms)]
    procs = [subprocess.Popen([*me, "pub", "--size", str(size), *common], env=env, stdout=subprocess.PIPE, text=True)]
    procs += [subprocess.Popen([*me, "sub", *common], env=env, stdout=subprocess.PIPE, text=True)
              for _ in range(subscribers)]
    try:
        outputs = [float(p.communicate(timeout=SETTLE_S + samples * period_ms / 1e3 + 60)[0]) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    receives = outputs[1:]
    return {"bytes": size, "subscribers": subscribers, "put_ms": round(outputs[0], 3),
            "receive_ms": round(sum(receives) / len(receives), 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--sizes", default="1000,20000,70000,470000", help="payload sizes in bytes, comma-separated")
    parser.add_argument("--subscribers", type=at_least(1), default=3)
    parser.add_argument("--samples", type=at_least(10), default=400)
    parser.add_argument("--period-ms", type=float, default=10.0, help="time between two samples (default 10)")
    parser.add_argument("--json", action="store_true", help="one JSON object on the last line")
    parser.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--size", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "pub":
        print(publish(args.endpoint, args.size, args.samples, args.period_ms / 1e3))
        return 0
    if args.role == "sub":
        print(subscribe(args.endpoint, args.samples))
        return 0
    rows = [measure(int(size), args.subscribers, args.samples, args.period_ms) for size in args.sizes.split(",")]
    print(f"eclipse-zenoh {version('eclipse-zenoh')}, {args.subscribers} subscribers, one sample every {args.period_ms:g} ms, "
          f"{machine()}")
    print("| payload | CPU per put | CPU per receive, each subscriber |")
    print("|---|---|---|")
    for row in rows:
        print(f"| {row['bytes']:,} B | {row['put_ms']:.3f} ms | {row['receive_ms']:.3f} ms |")
    if args.json:
        print(json.dumps({"machine": machine(), "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
