"""Each service's own work per tick, with no network: a recording's inputs replayed into it in-process.

    .venv/bin/python benchmarks/services.py RUN.mcap [--services world,agents,medium,recorder]
        [--skip TICKS] [--repeat R] [--profile] [--json]

`utsim bench` times the whole pipeline, where every service also pays for zenoh (a
sample in or out costs tens of microseconds of CPU), for the thread hand-overs between
zenoh's threads and Python's, and for sharing two cores with the others. This replays
what each service received in a recorded run (`utsim bench --out DIR` keeps one) into
that service's own code, one process, no network (the services' zenoh sessions have no
endpoints: what they publish goes nowhere), and times it per tick:

* world: the tick's AgentStep applied, one control period (the vehicles' physics steps, neighbours,
  collisions, sensing, events), the StateFrame encoded;
* agents: the StateFrame decoded, then the host's own `AgentHost.step` with the
  deliveries of the tick before (the deliveries taken in, one autopilot step), the
  AgentStep encoded;
* medium: the AgentSteps of the tick before decoded, then the medium's own
  `Medium.deliver_tick` with this tick's frame, the DeliveryBatches and the MediumStep
  encoded;
* recorder: every sample checked and written to an MCAP file (chunked, compressed),
  with the visual layer;
* uspace (a run with a U-space service): the AgentSteps of the tick before decoded, then the
  service's own `Airspace.tick` with this tick's frame (intents decided, conformance,
  constraints, Remote ID), the UspaceStep and its events encoded. The agents replay takes
  the recorded UspaceSteps in as the host does.

The world steps its own physics from the recorded commands, so its trajectories follow
the recording only while nothing differs; the agents see the recorded frames. Times are
the best of the repetitions, after the first `--skip` ticks (imports and caches warm).
The difference between these and `utsim bench`'s CPU per tick is what the transport and
the scheduling cost.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import logging
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.attach import attach as attach_algorithms
from agents.autopilot import Autopilots
from agents.comms.deliveries import Deliveries
from agents.comms.link import HostLink
from agents.config import AgentHostConfig
from agents.host import AgentHost
from cli.bench import at_least, machine
from medium.channel import Channel
from medium.config import MediumConfig
from medium.service import Medium
from readers.logs import scenario_of
from recorder.mcap_file import McapRecording
from recorder.pipeline import Pipeline, Received
from utsim.clock import s_to_ns
from utsim.errors import UtsimError
from utsim.foxglove import VisualLayer
from utsim.garbage import DropCounter
from utsim.keys import Keys
from utsim.messages import AgentStep, DeliveryBatch, MediumStep, StateFrame, UspaceStep
from utsim.recording import iter_raw, read_metadata
from utsim.scenario import Scenario
from utsim.seal import RunSeal
from utsim.wire import first_tick
from utsim.zconfig import ZenohOptions, open_session

log = logging.getLogger("benchmarks.services")
MEDIUM_NAME = "medium"


@dataclass
class Inputs:
    """What the services received in a recorded run, in order."""

    scenario: Scenario
    run_id: str
    samples: list[Received] = field(default_factory=list)
    """Sealed again for the replay (`seal`), as the recorder received them."""
    seal: RunSeal = field(default_factory=RunSeal.new)
    frames: list[bytes] = field(default_factory=list)
    """StateFrame payloads by tick."""
    steps: dict[int, list[bytes]] = field(default_factory=lambda: defaultdict(list))
    """AgentStep payloads per tick."""
    deliveries: dict[int, list[bytes]] = field(default_factory=lambda: defaultdict(list))
    """DeliveryBatch payloads per tick."""
    medium: dict[int, bytes] = field(default_factory=dict)
    """MediumStep payload per tick (of the one medium)."""
    uspace: dict[int, bytes] = field(default_factory=dict)
    """UspaceStep payload per tick (of the one U-space service, if the run had one)."""
    seed: int = 0
    """The run's seed (the world's JoinReply gives it to every participant)."""
    hosts: dict[str, int] = field(default_factory=dict)
    """Agent host -> the smallest UAV id it flew, in that order (share i of K is the i-th block of ids)."""


def load(path: str) -> Inputs:
    scenario = scenario_of(path)
    if scenario is None:
        raise UtsimError(f"{path}: the recording holds no scenario")
    inputs: Inputs | None = None
    for schema, channel, message in iter_raw(path):
        parts = channel.topic.split("/")
        if parts[0] != "utsim" or len(parts) < 4:
            continue
        if inputs is None:
            inputs = Inputs(scenario, parts[1])
        data = bytes(message.data)
        name = schema.name.rsplit(".", 1)[-1] if schema else ""
        if parts[2] != "recorder" and name != "RunEnd":
            attachment = inputs.seal.attachment(channel.topic, message.log_time, data)
            inputs.samples.append(Received(channel.topic, data, attachment, message.publish_time))
        if name == "StateFrame":
            inputs.frames.append(data)
        elif name == "AgentStep":
            inputs.steps[first_tick(data)].append(data)
            step = AgentStep.decode(data, transmissions=False)
            if step.host not in inputs.hosts and step.ids.size:
                inputs.hosts[step.host] = int(step.ids.min())
        elif name == "DeliveryBatch":
            inputs.deliveries[first_tick(data)].append(data)
        elif name == "UspaceStep":
            inputs.uspace[first_tick(data)] = data
        elif name == "MediumStep":
            if first_tick(data) in inputs.medium:
                raise UtsimError(f"{path}: more than one medium; replay a run with one")
            inputs.medium[first_tick(data)] = data
    if inputs is None or not inputs.frames:
        raise UtsimError(f"{path}: no state frames recorded")
    ticks = [first_tick(data) for data in inputs.frames]
    if ticks != list(range(len(ticks))) or not StateFrame.decode(inputs.frames[0]).lockstep:
        raise UtsimError(f"{path}: not a lockstep run recorded from tick 0 with every frame "
                         f"(ticks {ticks[0]}..{ticks[-1]}, {len(ticks)} frames)")
    seed = read_metadata(path).get("utsim", {}).get("seed")  # the recorder writes the run's
    inputs.seed = int(seed) if seed is not None else scenario.seed
    inputs.hosts = dict(sorted(inputs.hosts.items(), key=lambda item: item[1]))
    return inputs


@dataclass
class Replay:
    """One service fed a recording: `setup` starts it afresh, `work(tick)` handles one tick and
    returns what it would publish (comparable with `recorded(tick)`, None when there is nothing to compare)."""

    ticks: range
    setup: Callable[[], None]
    work: Callable[[int], bytes | None]
    recorded: Callable[[int], bytes | None]
    close: Callable[[], None] = lambda: None


@dataclass(frozen=True)
class Measured:
    ms_per_tick: float
    """Best over the repetitions of the mean ms per tick after the warm-up ticks."""
    compared: int
    """Ticks whose output was compared with the recording."""
    differs: int | None
    """The first tick whose output differs from the recording (None: none of those compared)."""

    @property
    def as_recorded(self) -> bool | None:
        """True: every tick compared came out as recorded; None: nothing could be compared."""
        return None if not self.compared else self.differs is None


def measure(replay: Replay, skip: int, repeat: int, profiler: cProfile.Profile | None = None) -> Measured:
    """Time `replay` (best of `repeat`, after `skip` warm-up ticks), then check its output against the recording.

    `profiler` profiles the timed ticks of the first attempt (not the set-up, nor the warm-up ticks).
    """
    ticks = replay.ticks
    best = float("inf")
    differs: int | None = None
    compared = 0
    try:
        for attempt in range(repeat):
            replay.setup()
            for tick in ticks[:skip]:
                replay.work(tick)
            if profiler is not None and attempt == 0:
                profiler.enable()
            start = time.perf_counter()
            for tick in ticks[skip:]:
                replay.work(tick)
            best = min(best, (time.perf_counter() - start) / max(len(ticks) - skip, 1) * 1e3)
            if profiler is not None and attempt == 0:
                profiler.disable()
        replay.setup()  # once more, untimed, checking each tick's output against the recording
        for tick in ticks:
            out = replay.work(tick)
            want = replay.recorded(tick)
            if out is None or want is None:
                continue
            compared += 1
            if out != want:
                differs = tick
                break
    finally:
        replay.close()
    return Measured(best, compared, differs)


def _only(payloads: list[bytes]) -> bytes | None:
    return payloads[0] if len(payloads) == 1 else None


def agents(inputs: Inputs) -> Replay:
    scenario = inputs.scenario
    ids = [uav.id for uav in scenario.uavs]
    sites = [site.id for site in scenario.radio_sites]  # one host runs every site
    single = len(inputs.hosts) == 1
    name = next(iter(inputs.hosts)) if single else "agents"
    keys = Keys(inputs.run_id)
    session = open_session(ZenohOptions())  # no endpoints: its steps go nowhere
    state: dict[str, Any] = {}

    def setup() -> None:
        if "host" in state:
            state.pop("host").link.close()
        pilots = Autopilots.for_scenario(scenario, ids, seed=inputs.seed, site_ids=sites)
        attach_algorithms(pilots, scenario, None, inputs.seed, None)
        deliveries: Deliveries[DeliveryBatch] = Deliveries()
        link = HostLink(session, keys, name, deliveries, inputs.seal)
        state["host"] = AgentHost(AgentHostConfig(inputs.run_id, name), pilots, link, deliveries,
                                  s_to_ns(scenario.step_s))

    def work(tick: int) -> bytes:
        frame = StateFrame.decode(inputs.frames[tick])
        batches = [DeliveryBatch.decode(data) for data in inputs.deliveries.get(frame.tick - 1, ())]
        if (answer := inputs.uspace.get(frame.tick - 1)) is not None:
            state["host"].take_uspace(UspaceStep.FromString(answer))
        return state["host"].step(frame, batches).encode()  # what the host publishes, once it has its inputs

    def close() -> None:
        if "host" in state:
            state.pop("host").link.close()
        session.close()

    # one host flew the whole fleet: its AgentSteps are what this replay must produce
    recorded = (lambda tick: _only(inputs.steps.get(tick, []))) if single else (lambda tick: None)
    return Replay(range(len(inputs.frames)), setup, work, recorded, close)


def medium(inputs: Inputs) -> Replay:
    scenario = inputs.scenario
    keys = Keys(inputs.run_id)
    session = open_session(ZenohOptions())  # no endpoints (the medium publishes only when it serves)
    state: dict[str, Any] = {}

    name = next((MediumStep.decode(data).name for data in inputs.medium.values()), MEDIUM_NAME)

    def setup() -> None:
        channel = Channel.for_scenario(scenario, seed=inputs.seed)
        state["medium"] = Medium(session, keys, MediumConfig(inputs.run_id, name), scenario, channel, inputs.seal)

    def work(tick: int) -> bytes:
        frame = StateFrame.decode(inputs.frames[tick])
        hosts = sorted({p.split("/", 1)[1] for p in frame.answered if p.startswith("agents/")})  # as the service
        steps = [step for step in (AgentStep.decode(data) for data in inputs.steps.get(frame.tick - 1, ()))
                 if step.host in hosts]
        out = state["medium"].deliver_tick(frame, steps, hosts)
        for batch in out.batches.values():
            batch.encode()
        return out.step.encode()

    return Replay(range(len(inputs.frames)), setup, work, lambda tick: inputs.medium.get(tick), session.close)


def uspace(inputs: Inputs) -> Replay:
    from uspace.service import Airspace
    from utsim.proto.utsim_pb2 import EventBatch

    state: dict[str, Any] = {}

    def setup() -> None:
        state["airspace"] = Airspace(inputs.scenario, next(
            (UspaceStep.FromString(data).name for data in inputs.uspace.values()), "uspace"))

    def work(tick: int) -> bytes:
        frame = StateFrame.decode(inputs.frames[tick])
        hosts = {p.split("/", 1)[1] for p in frame.answered if p.startswith("agents/")}
        steps = [step for step in (AgentStep.decode(data) for data in inputs.steps.get(frame.tick - 1, ()))
                 if step.host in hosts]
        answer, events = state["airspace"].tick(frame, steps)
        if events:
            EventBatch(tick=frame.tick, sim_time_ns=frame.sim_time_ns, events=events).SerializeToString()
        return answer.SerializeToString()

    if not inputs.uspace:
        raise UtsimError("the recording holds no UspaceStep: its run had no U-space service")
    return Replay(range(len(inputs.frames)), setup, work, lambda tick: inputs.uspace.get(tick))


def recorder(inputs: Inputs) -> Replay:
    keys = Keys(inputs.run_id)
    by_tick: list[list[Received]] = [[] for _ in inputs.frames]
    tick = 0
    for sample in inputs.samples:  # each frame with the samples that follow it
        if sample.key == keys.state:
            tick = first_tick(sample.payload)
        if 0 <= tick < len(by_tick):
            by_tick[tick].append(sample)
    state: dict[str, Any] = {}
    folder = tempfile.TemporaryDirectory(prefix="utsim-services-")

    def finish() -> None:
        if "recording" in state:
            state.pop("recording").finish()

    def setup() -> None:
        finish()
        recording = McapRecording.create(Path(folder.name) / "replay.mcap")
        state.update(recording=recording, pipeline=Pipeline(
            recording, keys, "recorder", lambda *_: None, 1.0, DropCounter(log), seal=inputs.seal,
            visual=VisualLayer(inputs.scenario)))

    def work(tick: int) -> None:
        pipeline = state["pipeline"]
        for sample in by_tick[tick]:
            pipeline.handle(sample)

    def close() -> None:
        finish()
        folder.cleanup()

    return Replay(range(len(inputs.frames)), setup, work, lambda tick: None, close)


def world(inputs: Inputs) -> Replay:
    from world.core import Simulation
    from world.fleet import Fleet
    from world.participants import Registry
    from world.scene import Scene

    scenario = inputs.scenario
    hosts = list(inputs.hosts)
    state: dict[str, Any] = {}

    def close_scene() -> None:
        if "scene" in state:
            state.pop("scene").close()

    def setup() -> None:
        close_scene()
        fleet = Fleet.from_scenario(scenario)
        scene = Scene(scenario.objects, inflate_m=float(fleet.radius_m.max()) if fleet.size else 0.0)
        registry = Registry(fleet.size, len(scenario.radio_sites))
        for i, host in enumerate(hosts):
            registry.admit("agents", host, i, len(hosts))
        state.update(scene=scene, registry=registry, sim=Simulation(scenario, fleet, scene, inputs.seed))

    def work(tick: int) -> bytes:
        sim = state["sim"]
        answers = {f"agents/{step.host}": step for step in (AgentStep.decode(d, transmissions=False)
                                                             for d in inputs.steps.get(tick, ()))}
        sim.take_answers(answers, state["registry"].owned_rows)
        sim.physics(tick + 1)
        sim.frame(tick + 1, sorted(answers)).encode()  # what the service publishes
        sim.sense()
        batch = sim.take_events(tick + 1)
        if batch is not None:
            batch.SerializeToString()  # what the service publishes (sealing aside)
        return _state_of(sim.fleet.position, sim.fleet.status)

    def recorded(tick: int) -> bytes | None:
        if tick + 1 >= len(inputs.frames):
            return None
        frame = StateFrame.decode(inputs.frames[tick + 1])
        return _state_of(frame.position, frame.status)

    return Replay(range(len(inputs.frames) - 1), setup, work, recorded, close_scene)


def _state_of(position: np.ndarray, status: np.ndarray) -> bytes:
    """A frame's positions (as sent, float32) and status, to compare with the recording."""
    return np.asarray(position, np.float32).tobytes() + np.asarray(status, np.uint32).tobytes()


SERVICES: dict[str, Callable[[Inputs], Replay]] = {
    "world": world, "agents": agents, "medium": medium, "recorder": recorder, "uspace": uspace}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("recording", help="an MCAP recorded by utsim (utsim bench --out DIR keeps DIR/run.mcap)")
    parser.add_argument("--skip", type=at_least(0), default=50, metavar="TICKS",
                        help="warm-up ticks not timed (default 50)")
    parser.add_argument("--repeat", type=at_least(1), default=3, metavar="R", help="best of R replays (default 3)")
    parser.add_argument("--services", default="world,agents,medium,recorder",
                        help=f"which, comma-separated, of {', '.join(SERVICES)} (default: all but uspace)")
    parser.add_argument("--profile", action="store_true",
                        help="print each service's 25 costliest functions (cProfile, own time) after its figure")
    parser.add_argument("--json", action="store_true", help="one JSON object on the last line")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    wanted = [s.strip() for s in args.services.split(",") if s.strip()]
    unknown = [s for s in wanted if s not in SERVICES]
    if unknown:
        parser.error(f"unknown service {unknown[0]!r} (known: {', '.join(SERVICES)})")
    try:
        inputs = load(args.recording)
    except (OSError, UtsimError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    skip = min(args.skip, len(inputs.frames) // 2)
    result: dict[str, Any] = {"uavs": len(inputs.scenario.uavs), "ticks": len(inputs.frames) - skip,
                              "machine": machine(), "ms_per_tick": {}, "as_recorded": {}}
    for name in wanted:
        profiler = cProfile.Profile() if args.profile else None
        try:
            replay = SERVICES[name](inputs)
        except UtsimError as exc:
            print(f"{name:9s} skipped: {exc}")
            continue
        got = measure(replay, skip, args.repeat, profiler)
        result["ms_per_tick"][name] = round(got.ms_per_tick, 4)
        result["as_recorded"][name] = got.as_recorded
        said = {None: ", output not compared", True: f", output as recorded ({got.compared} ticks compared)",
                False: f", output differs from the recording at tick {got.differs}"}[got.as_recorded]
        print(f"{name:9s} {got.ms_per_tick:7.3f} ms per tick{said}")
        if profiler:
            pstats.Stats(profiler).sort_stats("tottime").print_stats(25)
    total = sum(result["ms_per_tick"].values())
    result["total_ms_per_tick"] = round(total, 4)
    print(f"{'total':9s} {total:7.3f} ms per tick ({len(inputs.scenario.uavs)} UAVs, {result['ticks']} ticks, "
          f"{result['machine']})")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
