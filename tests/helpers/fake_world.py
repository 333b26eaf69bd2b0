"""A fake world for testing one service over zenoh, and a service's main() on a thread.

The world answers the join queryable (the basic scenario, seed 1, a run key of its own), notes the
liveliness tokens that come, and publishes what the test tells it to, sealed for its run.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from pathlib import Path

import zenoh

from utsim.keys import Keys
from utsim.messages import JoinReply, JoinRequest, parse
from utsim.seal import RunSeal
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "basic.xml"
TIMEOUT_S = 10.0
STEP_NS = 20_000_000


class FakeWorld:
    """A zenoh peer that answers the join queryable and publishes what the test tells it to."""

    def __init__(self, run_id: str, lockstep: bool = True) -> None:
        self.keys = Keys(run_id)
        self.lockstep = lockstep
        self.endpoint = loopback_endpoint(free_port())
        self.session = open_session(ZenohOptions(listen=(self.endpoint,)))
        self.seal = RunSeal.new()
        self.joined: queue.Queue[str] = queue.Queue()
        """"<role>/<name>" of every join request answered."""
        self.alive: queue.Queue[str] = queue.Queue()
        self._decls: list[zenoh.Subscriber[None] | zenoh.Queryable[None]] = [
            self.session.declare_queryable(self.keys.join, self._on_join),
            self.session.liveliness().declare_subscriber(self.keys.any_alive, self._on_alive, history=True),
        ]

    def _on_join(self, query: zenoh.Query) -> None:
        request = parse(JoinRequest, query.payload.to_bytes() if query.payload else b"")
        reply = JoinReply(accepted=True, run_id=self.keys.run_id, scenario_name=SCENARIO.name,
                          scenario_xml=SCENARIO.read_bytes(), seed=1, step_ns=STEP_NS, lockstep=self.lockstep,
                          run_key=self.seal.secret)
        query.reply(query.key_expr, reply.SerializeToString())
        self.joined.put(f"{request.role}/{request.name}")  # type: ignore[attr-defined]

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.alive.put("/".join(self.keys.relative(str(sample.key_expr))[1:]))

    def wait_alive(self, who: str) -> None:
        """Until `who` ("<role>/<name>") has declared its token (queue.Empty after TIMEOUT_S without one)."""
        while self.alive.get(timeout=TIMEOUT_S) != who:
            pass

    def listen(self, key: str) -> queue.Queue[zenoh.Sample]:
        q: queue.Queue[zenoh.Sample] = queue.Queue()
        self._decls.append(self.session.declare_subscriber(key, q.put))
        return q

    def put(self, key: str, payload: bytes, sim_time_ns: int) -> None:
        """A sample sealed for the run, as the world and the participants send them."""
        self.session.put(key, payload, attachment=self.seal.attachment(key, sim_time_ns, payload))

    def close(self) -> None:
        for decl in self._decls:
            decl.undeclare()
        self.session.close()


class Service:
    """A service's main(*args, stop=...) running in a thread, stopped for sure at teardown."""

    def __init__(self, target: Callable[..., int], *args: object) -> None:
        self.stop = threading.Event()
        self.result: queue.Queue[int] = queue.Queue()
        self.thread = threading.Thread(target=lambda: self.result.put(target(*args, stop=self.stop)), daemon=True)
        self.thread.start()

    def exit_code(self) -> int:
        return self.result.get(timeout=TIMEOUT_S)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(TIMEOUT_S)
        assert not self.thread.is_alive()
