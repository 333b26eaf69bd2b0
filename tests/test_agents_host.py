"""An agent host against a fake world (and fake medium) over zenoh on loopback.

The test session plays the world: it answers the join queryable with the paper's
basic scenario, waits for the host's liveliness token, publishes StateFrames,
flies the setpoints of each AgentStep with the world's vehicles (world.flight) and relays the
host's transmissions back as a medium would. It ends the run with RunEnd.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from helpers import PointMassWorld

from agents.host import AgentHostConfig, main
from utsim import messages, scenario, zconfig
from utsim.keys import Keys
from utsim.scenario import Move
from utsim.seal import RunSeal

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "basic.xml"
STEP_NS = 20_000_000
DT_S = STEP_NS * 1e-9
HOST = "pilots"
MEDIUM = "fake"
MAX_TICKS = 2000
PERIODIC_TICKS = 250  # the scenario's 5 s period


class FakeWorld:
    """The world's side of the protocol, run from the test thread."""

    def __init__(self, run_id: str, port: int, lockstep: bool = True) -> None:
        self.keys = Keys(run_id)
        self.lockstep = lockstep
        self.xml = SCENARIO.read_bytes()
        self.scenario = scenario.loads(self.xml, SCENARIO.name)
        self.session = zconfig.open_session(zconfig.ZenohOptions(listen=(zconfig.loopback_endpoint(port),)))
        self.seal = RunSeal.new()
        self.joined: queue.Queue[messages.JoinRequest] = queue.Queue()
        self.alive = threading.Event()
        self.gone = threading.Event()
        self.steps: queue.Queue[tuple[messages.AgentStep, int | None]] = queue.Queue()
        self._declared: list[zenoh.Queryable[None] | zenoh.Subscriber[None]] = [
            self.session.declare_queryable(self.keys.join, self._on_join),
            self.session.liveliness().declare_subscriber(self.keys.alive("agents", HOST), self._on_alive),
            self.session.declare_subscriber(self.keys.step("agents", HOST), self._on_step),
        ]
        self.state = zconfig.publisher(self.session, self.keys.state)
        self.deliver = zconfig.publisher(self.session, self.keys.deliveries(MEDIUM, HOST))
        self.end = zconfig.publisher(self.session, self.keys.end)
        uavs = self.scenario.uavs
        self.ids = np.array([u.id for u in uavs], dtype=np.uint32)
        self.vehicles = PointMassWorld(uavs)
        self.position, self.velocity = self.vehicles.position, self.vehicles.velocity
        self.flags = np.zeros(len(uavs), dtype=np.uint32)

    def _on_join(self, query: zenoh.Query) -> None:
        request = messages.parse(messages.JoinRequest, query.payload.to_bytes() if query.payload else b"")
        self.joined.put(request)
        reply = messages.JoinReply(accepted=True, run_id=self.keys.run_id, scenario_name=SCENARIO.name,
                                   scenario_xml=self.xml, seed=1, step_ns=STEP_NS, lockstep=self.lockstep,
                                   owned_ids=self.ids.tolist(), run_key=self.seal.secret)
        query.reply(query.key_expr, reply.SerializeToString())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.alive.set()
        else:
            self.gone.set()

    def _on_step(self, sample: zenoh.Sample) -> None:
        self.steps.put((messages.AgentStep.decode(sample.payload.to_bytes()), zconfig.read_sim_time(sample)))

    def publish_frame(self, tick: int, answered: tuple[str, ...]) -> None:
        status = np.where(self.position[:, 2] > 0, messages.AIRBORNE, 0).astype(np.uint32) | self.flags
        frame = messages.StateFrame(tick, tick * STEP_NS, STEP_NS, self.lockstep, answered, self.ids,
                                    self.position.astype(np.float32), self.velocity.astype(np.float32),
                                    status, np.ones(self.ids.size, dtype=np.float32), self.vehicles.fleet.yaw_rad,
                                    self.vehicles.fleet.thrust_mean_n)
        self.put(self.state, self.keys.state, tick * STEP_NS, frame.encode())

    def put(self, publisher: zenoh.Publisher, key: str, sim_time_ns: int, payload: bytes) -> None:
        publisher.put(payload, attachment=self.seal.attachment(key, sim_time_ns, payload))

    def apply(self, step: messages.AgentStep) -> None:
        order = np.searchsorted(self.ids, step.ids)
        self.vehicles.fly(order, step.velocity, step.yaw, step.flags, step.battery)
        self.flags[order] = step.flags

    def relay(self, tick: int, step: messages.AgentStep) -> None:
        """As the medium would on frame tick+1: every transmission reaches every other UAV."""
        receivers, index = [], []
        for i, msg in enumerate(step.transmissions):
            for uav in self.ids:
                if uav != msg.sender:
                    receivers.append(uav)
                    index.append(i)
        batch = messages.DeliveryBatch(tick + 1, HOST, np.array(receivers, dtype=np.uint32),
                                       np.array(index, dtype=np.uint32), list(step.transmissions))
        self.put(self.deliver, self.keys.deliveries(MEDIUM, HOST), (tick + 1) * STEP_NS, batch.encode())

    def finish(self, tick: int) -> None:
        end = messages.RunEnd(tick=tick, sim_time_ns=tick * STEP_NS, reason="test over")
        self.put(self.end, self.keys.end, tick * STEP_NS, end.SerializeToString())

    def close(self) -> None:
        for declared in self._declared:
            declared.undeclare()
        self.session.close()


class Hosted:
    """An agent host (`main`) on its own thread, joined to `world`; `end_tick`: where a clean-up ends the run."""

    def __init__(self, world: FakeWorld, port: int, wait_timeout_s: float) -> None:
        self.world = world
        self.result: dict[str, int] = {}
        self.end_tick = 0
        config = AgentHostConfig(run_id=world.keys.run_id, name=HOST, join_timeout_s=10.0,
                                 wait_timeout_s=wait_timeout_s)
        options = zconfig.ZenohOptions(connect=(zconfig.loopback_endpoint(port),))
        self.thread = threading.Thread(target=lambda: self.result.update(code=main(config, options)), daemon=True)

    def __enter__(self) -> Hosted:
        self.thread.start()
        request = self.world.joined.get(timeout=15)
        assert (request.role, request.name) == ("agents", HOST)
        assert self.world.alive.wait(timeout=15)
        return self

    def end(self, tick: int) -> None:
        """RunEnd at `tick`; the host leaves."""
        self.world.finish(tick)
        self.thread.join(timeout=15)

    def __exit__(self, *exc: object) -> None:
        if self.thread.is_alive():
            self.end(self.end_tick)
        self.world.close()


def targets(world: FakeWorld) -> np.ndarray:
    return np.array([[a.target for a in u.actions if isinstance(a, Move)][-1] for u in world.scenario.uavs])


@pytest.mark.timeout(60)
@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "real-time"])
def test_the_host_answers_every_tick_and_flies_its_uavs_to_their_targets(lockstep: bool) -> None:
    port = zconfig.free_port()
    world = FakeWorld("agents-host-test", port, lockstep)
    tick = 0
    with Hosted(world, port, wait_timeout_s=5.0) as host:
        answered: tuple[str, ...] = ()
        sent: list[messages.UavMessage] = []
        while tick < MAX_TICKS:
            host.end_tick = tick
            world.publish_frame(tick, answered)
            step, sim_time_ns = world.steps.get(timeout=10)
            assert (step.tick, step.host, sim_time_ns) == (tick, HOST, tick * STEP_NS)
            assert step.ids.tolist() == [1, 2, 3] and step.velocity.shape == (3, 3)
            world.apply(step)
            world.relay(tick, step)
            sent += step.transmissions
            answered = (f"agents/{HOST}", f"medium/{MEDIUM}")
            if np.all(step.flags & messages.PLAN_DONE):
                break
            tick += 1
        host.end(tick)
    assert not host.thread.is_alive()
    assert host.result == {"code": 0}
    assert tick < MAX_TICKS, "the UAVs did not finish their plans"
    assert np.linalg.norm(world.position - targets(world), axis=1).max() < 0.3
    assert world.steps.empty()
    periodic_ticks = sorted({m.tick for m in sent if m.kind == messages.MessageKind.MESSAGE_PERIODIC})
    assert periodic_ticks == list(range(PERIODIC_TICKS, tick + 1, PERIODIC_TICKS))
    first = [m.msg_id for m in sent if m.sender == 1]
    assert first[:2] == [1 << 32 | 1, 1 << 32 | 2]  # periodic and status messages share one sequence per sender
    assert first == sorted(set(first))


@pytest.mark.timeout(60)
def test_the_host_stops_waiting_for_the_deliveries_of_a_medium_whose_token_goes() -> None:
    """Frame 3 lists the medium, whose batch for it never comes: the host answers once the medium's token goes,
    not after its 30 s wait."""
    port = zconfig.free_port()
    world = FakeWorld("agents-host-medium-gone", port)
    medium = world.session.liveliness().declare_token(world.keys.alive("medium", MEDIUM))
    answered = (f"agents/{HOST}", f"medium/{MEDIUM}")
    with Hosted(world, port, wait_timeout_s=30.0) as host:
        host.end_tick = 3
        for tick in range(3):  # the medium delivers what frame 2 waits for; what frame 3 waits for never comes
            world.publish_frame(tick, answered if tick else ())
            step = world.steps.get(timeout=10)[0]
            if tick == 0:
                world.relay(tick, step)
        world.publish_frame(3, answered)
        gone_at: list[float] = []

        def leave() -> None:
            gone_at.append(time.monotonic())
            medium.undeclare()

        leaving = threading.Timer(0.5, leave)
        leaving.start()
        step = world.steps.get(timeout=10)[0]
        answered_at = time.monotonic()
        leaving.join()
        assert step.tick == 3
        assert gone_at[0] <= answered_at < gone_at[0] + 5.0  # it waited while the medium was there, not after
        host.end(3)
    assert host.result == {"code": 0}


@pytest.mark.timeout(60)
def test_in_real_time_a_frame_the_run_end_overtook_is_still_answered() -> None:
    """The end's callback may run before the last frame's: the host answers that frame, then stops."""
    port = zconfig.free_port()
    world = FakeWorld("agents-host-overtaken", port, lockstep=False)
    with Hosted(world, port, wait_timeout_s=5.0) as host:
        host.end_tick = 3
        for tick in range(3):
            world.publish_frame(tick, (f"agents/{HOST}",))
            assert world.steps.get(timeout=10)[0].tick == tick
        world.finish(3)  # the end first, then the frame it ends on, a moment later
        time.sleep(0.2)
        world.publish_frame(3, (f"agents/{HOST}",))
        assert world.steps.get(timeout=10)[0].tick == 3
        host.thread.join(timeout=15)
    assert host.result == {"code": 0}


HOST_PROCESS = """
import logging, sys
from agents.host import AgentHostConfig, main
from utsim.zconfig import ZenohOptions
logging.basicConfig(level=logging.INFO)
sys.exit(main(AgentHostConfig(run_id=sys.argv[1], name=sys.argv[2]), ZenohOptions(connect=(sys.argv[3],))))
"""


@pytest.mark.timeout(60)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_host_leaves_the_run_and_exits_130(signum: signal.Signals) -> None:
    port = zconfig.free_port()
    world = FakeWorld("agents-signal-test", port)
    endpoint = zconfig.loopback_endpoint(port)
    process = subprocess.Popen([sys.executable, "-c", HOST_PROCESS, world.keys.run_id, HOST, endpoint],
                               cwd=SCENARIO.parents[2], stderr=subprocess.PIPE, text=True)
    try:
        assert world.alive.wait(timeout=30)
        world.publish_frame(0, ())
        step, _ = world.steps.get(timeout=10)
        assert step.tick == 0
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=15)
        assert process.returncode == 130, stderr
        assert world.gone.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        world.close()
