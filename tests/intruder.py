"""A peer that did not join a run, sending it what a stale recording, a bad link or a forger would.

Run as ``python tests/intruder.py RUN_ID WORLD_ENDPOINT OTHER_RUN.mcap``: it connects to the
world (printing ``ready`` once it listens), waits for frame 10, then publishes, on the run's own keys:

- the RunEnd of another run of the same scenario (taken from its recording), as a replay
  sends it (plain sim time) and sealed with another run's key; an empty RunEnd;
- a live frame, an agent step and a medium step of this run with one bit flipped (payload
  or attachment), and the same samples again unchanged (replayed, out of their tick);
- AgentSteps on the agent host's own key that send its UAVs climbing, sealed with a key of
  its own, for 20 ticks, from this second zenoh session under the host's name;
- garbage on every key, with random attachments, garbage join requests, and a join request
  for another participant than its key names (refused: no run key).

It prints, as one JSON line, how many samples it published and on which keys.
"""

from __future__ import annotations

import json
import random
import sys
import threading
import time

import numpy as np
import zenoh

from utsim.keys import Keys
from utsim.messages import MOTORS, POWERED, AgentStep, JoinReply, JoinRequest, StateFrame
from utsim.recording import records
from utsim.seal import RunSeal
from utsim.zconfig import ZenohOptions, open_session, sim_time_attachment

FROM_TICK = 10
FORGED_TICKS = 20
HOST = "agents"


class Seen:
    """The first live samples of the keys it copies, and the latest frame's tick."""

    def __init__(self) -> None:
        self.samples: dict[str, tuple[bytes, bytes]] = {}
        self.tick = -1
        self.changed = threading.Condition()

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else b""
        with self.changed:
            if key.endswith("/world/state"):
                self.tick = StateFrame.decode(payload).tick
            if self.tick >= FROM_TICK:
                self.samples.setdefault(key, (payload, attachment))
            self.changed.notify_all()

    def wait(self, done) -> None:  # type: ignore[no-untyped-def]
        with self.changed:
            assert self.changed.wait_for(done, 120), f"the run did not get there (tick {self.tick})"


def flipped(data: bytes, rng: random.Random) -> bytes:
    out = bytearray(data)
    bit = rng.randrange(len(out) * 8)
    out[bit // 8] ^= 1 << (bit % 8)
    return bytes(out)


def garbage(rng: random.Random) -> list[bytes]:
    frame = StateFrame(3, 60_000_000, 20_000_000, True, (), np.arange(1, 4, dtype=np.uint32),
                       np.zeros((3, 3), np.float32), np.full((3, 3), np.nan, np.float32), np.ones(3, np.uint32),
                       np.ones(3, np.float32)).encode()
    return [rng.randbytes(rng.randint(1, 300)) for _ in range(5)] + [
        b"", frame[: len(frame) // 2], frame, frame + b"\xff\xff", bytes(200_000), b"\x08" + b"\xff" * 11]


def main(run_id: str, endpoint: str, other_run: str) -> None:
    keys = Keys(run_id)
    rng = random.Random(20)
    sent: dict[str, int] = {}
    session = open_session(ZenohOptions(connect=(endpoint,)))
    seen = Seen()
    copied = [keys.state, keys.step("agents", HOST), keys.step("medium", "medium")]
    subs = [session.declare_subscriber(key, seen.on_sample) for key in copied]
    print("ready", flush=True)

    def put(key: str, payload: bytes, attachment: bytes | None) -> None:
        session.put(key, payload, attachment=attachment,  # each one reaches the run: all are counted there
                    congestion_control=zenoh.CongestionControl.BLOCK)
        sent[key.removeprefix(keys.prefix + "/")] = sent.get(key.removeprefix(keys.prefix + "/"), 0) + 1

    try:
        seen.wait(lambda: all(k in seen.samples for k in copied))
        stale_end = next(r for r in records(other_run, ["RunEnd"]))
        put(keys.end, stale_end.data, sim_time_attachment(stale_end.log_time_ns))
        put(keys.end, stale_end.data, RunSeal.new().attachment(keys.end, stale_end.log_time_ns, stale_end.data))
        put(keys.end, b"", None)
        for key in copied:
            payload, attachment = seen.samples[key]
            put(key, flipped(payload, rng), attachment)
            put(key, payload, flipped(attachment, rng))
            put(key, payload, attachment)
        targets = [keys.state, keys.events, keys.end, keys.step("agents", HOST), keys.step("medium", "medium"),
                   keys.step("recorder", "recorder"), keys.deliveries("medium", HOST), keys.step("agents", "rogue")]
        for key in targets:
            for payload in garbage(rng):
                put(key, payload, rng.randbytes(rng.choice([0, 8, 24])) or None)
        forger = RunSeal.new()
        step_key = keys.step("agents", HOST)
        start = seen.tick
        for tick in range(start, start + FORGED_TICKS):
            seen.wait(lambda t=tick: seen.tick >= t)
            frame_ns = seen.tick * StateFrame.decode(seen.samples[keys.state][0]).step_ns
            step = AgentStep(seen.tick, HOST, np.array([1, 2, 3], np.uint32), np.tile([0.0, 0.0, 8.0], (3, 1)),
                             np.full(3, POWERED | MOTORS, np.uint32), np.ones(3, np.float32)).encode()
            put(step_key, step, forger.attachment(step_key, frame_ns, step))
        assert seen.tick < 250, f"the run was nearly over (tick {seen.tick}) before the last forged sample"
        for _ in range(3):
            for reply in session.get(keys.join_as("agents", HOST), payload=rng.randbytes(40), timeout=5.0):
                assert reply.ok is not None  # the world answers a garbage join with a refusal
        as_another = JoinRequest(role="recorder", name="spy").SerializeToString()
        (reply,) = session.get(keys.join_as("agents", HOST), payload=as_another, timeout=5.0)
        refusal = JoinReply.FromString(reply.ok.payload.to_bytes())
        assert not refusal.accepted and not refusal.run_key and "asked on" in refusal.error, refusal
        time.sleep(0.5)  # let the last samples leave before the session closes
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
    print(json.dumps(sent), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:4])
