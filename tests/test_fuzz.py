"""Property-based fuzzing of every input a run takes from outside: scenario XML, wire messages, MAVLink commands.

No input crashes or hangs: each is accepted or refused with one of UTSim's own errors (UtsimError).
Each property is bounded (max_examples, deadline) so the whole file stays well under a minute.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers import PointMassWorld, uav
from helpers.commands import ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree
from pymavlink.dialects.v20 import common as mav
from test_wire import frame

from agents.autopilot import Autopilots
from agents.mavlink.udp import UdpLink
from agents.mavlink.vehicle import Vehicle
from utsim.constraints import from_wire
from utsim.errors import UtsimError
from utsim.messages import (
    AgentStep,
    DeliveryBatch,
    Event,
    EventBatch,
    JoinReply,
    JoinRequest,
    MediumStep,
    RecorderStep,
    RunEnd,
    StateFrame,
    Transmissions,
    UavMessage,
    Vec3,
    parse,
)
from utsim.proto import utsim_pb2 as pb
from utsim.scenario import loads

SCENARIOS = sorted(p for p in (ROOT / "scenarios").rglob("*.xml") if p.name != "uav_types.xml")
FUZZ = settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.too_slow], derandomize=True)

# --- scenario XML ------------------------------------------------------------------------------------

NASTY_VALUES = st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e309", "-1e309", "1e30", "-0", "0x10",
                                "99999999999999999999999", "-1", "abc", "1,5", "move", "setSpeed", "x", "<", "&",
                                "&amp;", "]]>", "\x00", "\ud7ff", "🛩", "move x1e400 y0 z0", "setSpeed nan"])

XML_SAFE = NASTY_VALUES.filter(lambda v: "\x00" not in v)


@st.composite
def mutated_xml(draw: st.DrawFn) -> tuple[Path, bytes]:
    path = draw(st.sampled_from(SCENARIOS))
    data = bytearray(path.read_bytes())
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "replace-value", "duplicate", "flip"]))
        at = draw(st.integers(0, len(data)))
        if op == "delete":
            del data[at:at + draw(st.integers(1, 200))]
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=20))
        elif op == "flip" and data:
            at = min(at, len(data) - 1)
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "duplicate":
            data[at:at] = data[at:at + draw(st.integers(1, 300))]
        else:  # replace the text between the next pair of quotes or tags with a nasty value
            opener = data.find(b'"' if draw(st.booleans()) else b">", at)
            closer = data.find(b'"' if data[opener:opener + 1] == b'"' else b"<", opener + 1)
            if 0 <= opener < closer:
                data[opener + 1:closer] = draw(NASTY_VALUES).encode("utf-8", "surrogatepass")
    return path, bytes(data)


@st.composite
def mutated_tree(draw: st.DrawFn) -> tuple[Path, bytes]:
    """Well-formed XML with elements' text, attributes or children changed: reaches the loader's checks."""
    path = draw(st.sampled_from(SCENARIOS))
    root = etree.fromstring(path.read_bytes())
    for _ in range(draw(st.integers(1, 4))):
        elements = [el for el in root.iter() if isinstance(el.tag, str)]
        el = elements[draw(st.integers(0, len(elements) - 1))]
        op = draw(st.sampled_from(["text", "text", "remove", "duplicate", "attribute", "empty"]))
        parent = el.getparent()
        if op == "text":
            el.text = draw(st.one_of(XML_SAFE, st.floats().map(repr), st.integers().map(str),
                                     st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]),
                                             max_size=12)))
        elif op == "remove" and parent is not None:
            parent.remove(el)
        elif op == "duplicate" and parent is not None:
            parent.insert(parent.index(el), copy.deepcopy(el))
        elif op == "attribute":
            el.set(draw(st.sampled_from(["id", "name", "type", "{http://www.w3.org/2001/XMLSchema-instance}nil"])),
                   draw(XML_SAFE))
        elif op == "empty":
            el.clear()
    return path, etree.tostring(root, xml_declaration=True, encoding="utf-8")


@FUZZ
@given(st.one_of(mutated_xml(), mutated_tree()))
def test_mutated_scenarios_load_or_fail_with_a_scenario_error(case: tuple[Path, bytes]) -> None:
    path, data = case
    try:
        scenario = loads(data, str(path), path.parent)
    except UtsimError as exc:
        assert str(exc)  # says where and what
        return
    for u in scenario.uavs:
        assert np.isfinite(np.asarray(u.position, dtype=float)).all(), u


# --- wire messages -----------------------------------------------------------------------------------

def _valid_encodings() -> dict[str, tuple[Callable[[bytes], object], bytes]]:
    msg = UavMessage(msg_id=(3 << 32) | 1, kind=pb.MESSAGE_PERIODIC, sender=3, position=Vec3(x=1, y=2, z=3),
                     speed_mps=5.0)
    step = AgentStep(tick=9, host="h", ids=np.array([1, 3], np.uint32),
                     velocity=np.array([[0, 0, 14.7], [1, 2, 3]], np.float32), flags=np.array([1, 17], np.uint32),
                     battery=np.array([0.5, 1.0], np.float32), transmissions=[msg],
                     intents=[pb.OperationalIntent(uav=3, points=[0, 0, 0, 0, 0, 20, 90, 0, 20], times_s=[0, 4, 15],
                                                   start_s=2.0, latest_start_s=600.0, priority=1)])
    crane = pb.Constraint(name="crane", kind="no-fly", floor_m=0, ceiling_m=50, polygon=[0, 0, 10, 0, 10, 10])
    answer = pb.UspaceStep(tick=3, name="uspace", constraints=[crane], decisions=[
        pb.Authorisation(uav=3, approved=True, start_s=12.5, delay_s=10.5, why="after a")])
    medium = MediumStep(4, "medium", np.array([1 << 40, 5], np.uint64), np.array([1, 5], np.uint32),
                        np.array([256, 2], np.uint32), np.array([1, 3], np.uint32), np.array([2, 0], np.uint32),
                        np.array([0, 9], np.uint32), np.array([3, 3], np.uint64))
    batch = DeliveryBatch(5, "h", np.array([2, 3], np.uint32), np.array([0, 0], np.uint32), [msg])
    pairs = pb.PairEvents(kind=[pb.EVENT_LOS_START, pb.EVENT_LOS_END], uav=[1, 1], other_uav=[2, 2],
                          sim_time_ns=[20_000_000, 60_000_000], distance_m=[0.0, 12.5], severity=[0.0, 0.6],
                          time_to_los_s=[0.0, 0.0], open_at_end=[False, True])
    small = {
        "UavMessage": msg, "Vec3": Vec3(x=1.5, y=-2, z=3),
        "Event": Event(kind=pb.EVENT_COLLIDED, uav=2, other="tree", detail="x"),
        "EventBatch": EventBatch(events=[Event(kind=pb.EVENT_LANDED, uav=1)], pairs=pairs),
        "PairEvents": pairs,
        "RecorderStep": RecorderStep(), "RunEnd": RunEnd(sim_time_ns=5, reason="done"),
        "JoinRequest": JoinRequest(role="agents", name="a", share_index=1, share_count=2),
        "JoinReply": JoinReply(accepted=True, owned_ids=[1, 2], scenario_xml=b"<a/>"),
        "MavlinkFrames": pb.MavlinkFrames(frames=[b"\xfd\x09"], sim_time_ns=7),
        "ReplayControl": pb.ReplayControl(paused=True, speed=2.0, sim_time_ns=9),
        "RefusedSample": pb.RefusedSample(key="utsim/r/world/end", reason="not sealed", payload=b"\x08\x01"),
        "UspaceStep": answer, "Authorisation": answer.decisions[0], "Constraint": crane,
        "OperationalIntent": step.intents[0],
    }
    out: dict[str, tuple[Callable[[bytes], object], bytes]] = {
        "StateFrame": (StateFrame.decode, frame(3).encode()),
        "AgentStep": (AgentStep.decode, step.encode()),
        "AgentStep-no-transmissions": (lambda b: AgentStep.decode(b, transmissions=False), step.encode()),
        "MediumStep": (MediumStep.decode, medium.encode()),
        "DeliveryBatch": (DeliveryBatch.decode, batch.encode()),
        "Transmissions": (Transmissions.decode, Transmissions.of([msg, UavMessage(sender=4, text="status")]).encode()),
        "Constraint-as-zone": (lambda b: from_wire(parse(pb.Constraint, b)), crane.SerializeToString()),
    }
    for name, message in small.items():
        out[name] = ((lambda b, t=type(message): parse(t, b)), message.SerializeToString())
    return out


DECODERS = _valid_encodings()


def test_every_message_type_of_the_schema_is_fuzzed() -> None:
    names = {name.split("-")[0] for name in DECODERS}
    assert names == set(pb.DESCRIPTOR.message_types_by_name)


def _decodes_or_refuses(decode: Callable[[bytes], object], data: bytes) -> None:
    try:
        decode(data)
    except UtsimError as exc:
        assert str(exc)


@st.composite
def mutated(draw: st.DrawFn, valid: bytes) -> bytes:
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(data)))
        op = draw(st.sampled_from(["flip", "truncate", "insert", "varint", "duplicate"]))
        if op == "flip" and data:
            data[min(at, len(data) - 1)] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            del data[at:]
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "varint":  # an over-long or huge varint where a tag or length was
            data[at:at] = draw(st.sampled_from([b"\xff" * 10 + b"\x01", b"\x80" * 9 + b"\x7f",
                                                b"\xff\xff\xff\xff\x0f"]))
        else:
            data += data[at:at + draw(st.integers(1, 64))]
    return bytes(data)


@pytest.mark.parametrize("name", sorted(DECODERS))
@settings(max_examples=100, deadline=1000, derandomize=True)
@given(data=st.data())
def test_decoders_take_arbitrary_and_mutated_bytes(name: str, data: st.DataObject) -> None:
    decode, valid = DECODERS[name]
    decode(valid)  # the unmutated encoding is read
    blob = data.draw(st.one_of(st.binary(max_size=300), mutated(valid)), label="bytes")
    _decodes_or_refuses(decode, blob)


# --- MAVLink commands through the vehicle path -------------------------------------------------------

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -0.0]))
INT32 = st.one_of(st.integers(-2**31, 2**31 - 1), st.sampled_from([0x7FFFFFFF, -2**31, 0, 1]))


def _vehicle() -> tuple[Autopilots, PointMassWorld, Vehicle, UdpLink]:
    craft = uav(1, (0, 0, 5), ["move x10 y10 z0"])
    pilots = Autopilots.for_uavs([craft], 5_000_000_000)
    world = PointMassWorld([craft])
    pilots.step(world.observe())
    link = UdpLink(1, ("127.0.0.1", 0), [])
    return pilots, world, Vehicle(pilots, 0, link), link


def _commands() -> st.SearchStrategy[int]:
    pilots, _, _, link = _vehicle()
    try:
        known = sorted(pilots.handler._table())
    finally:
        link.close()
    return st.one_of(st.sampled_from(known), st.integers(0, 65535))


@pytest.fixture(scope="module")
def vehicle() -> object:
    pilots, world, veh, link = _vehicle()
    yield pilots, world, veh
    link.close()


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(max_examples=300, deadline=2000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(kind=st.sampled_from(["long", "int"]), command=_commands(), params=st.lists(FLOATS, min_size=7, max_size=7),
       x=INT32, y=INT32, frame_id=st.sampled_from([0, 1, 3, 5, 6, 10, 11, 255]),
       target=st.sampled_from([0, 1, 1, 7]))
def test_command_long_and_int_with_extreme_params_are_acked_or_ignored(
        vehicle: tuple[Autopilots, PointMassWorld, Vehicle], kind: str, command: int, params: list[float],
        x: int, y: int, frame_id: int, target: int) -> None:
    pilots, world, veh = vehicle
    gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    if kind == "long":
        msg = mav.MAVLink_command_long_message(target, 1, command, 0, *params)
    else:
        msg = mav.MAVLink_command_int_message(target, 1, frame_id, command, 0, 0, *params[:4], x, y, params[6])
    decoded = mav.MAVLink(None).decode(bytearray(msg.pack(gcs)))
    acks, ignored = sum(veh.acks.values()), veh.ignored
    veh.handle(decoded, ("127.0.0.1", 9))
    assert sum(veh.acks.values()) + veh.ignored == acks + ignored + 1  # answered with an ack, or ignored (not ours)
    for _ in range(3):
        out = pilots.step(world.observe())
        assert np.isfinite(out.velocity).all() and np.isfinite(out.yaw).all()
        world.apply(out)
        assert np.isfinite(pilots.nav.target).all()
