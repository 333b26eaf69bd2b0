"""Links that go and come back: telling a participant that left from one cut off, the lease, and
samples fetched again from a publisher's cache. The namespace tests of cut links are in test_distributed."""

from __future__ import annotations

import argparse
import json
import threading
import time
from types import SimpleNamespace

import pytest
import zenoh
from helpers.commands import rid

import utsim.participant
from utsim.clock import TickGuard
from utsim.keys import Keys
from utsim.participant import Presence, WorldWatch, fell_silent
from utsim.zconfig import (
    LEASE_S,
    LINGER_STALL_S,
    ZenohOptions,
    add_arguments,
    cached_publisher,
    free_port,
    lease_for,
    loopback_endpoint,
    make_config,
    open_session,
    options_from_args,
    subscriber,
)
from world.participants import Departures

STEP_NS = 100_000_000


def token(keys: Keys, role: str, name: str, alive: bool) -> SimpleNamespace:
    """A liveliness sample as zenoh hands it to a subscriber."""
    return SimpleNamespace(kind=zenoh.SampleKind.PUT if alive else zenoh.SampleKind.DELETE,
                           key_expr=keys.alive(role, name))


@pytest.fixture
def session() -> zenoh.Session:
    s = open_session(ZenohOptions())
    yield s
    s.close()


def test_a_token_gone_after_half_a_lease_of_silence_is_a_cut_link() -> None:
    assert fell_silent(100.0, 12.0, now=106.0)
    assert not fell_silent(100.0, 12.0, now=105.9)  # it was talking: it crashed or ended
    assert not fell_silent(None, 12.0, now=1e9)  # never heard: it cannot have fallen silent


def test_a_participant_that_left_is_gone_after_the_grace_unless_its_token_comes_back(
        session: zenoh.Session, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(utsim.participant, "TOKEN_GRACE_S", 1.0)
    keys = Keys(rid("presence"))
    changed = threading.Event()
    hosts = Presence(session, keys, "agents", changed.set, lease_s=12.0)
    try:
        hosts.heard("agents/a")
        hosts.heard("agents/b")
        hosts._on_token(token(keys, "agents", "a", False))  # type: ignore[arg-type]
        hosts._on_token(token(keys, "agents", "b", False))  # type: ignore[arg-type]
        assert hosts.gone() == frozenset()  # not at once: a link closed at its far end looks the same
        hosts._on_token(token(keys, "agents", "b", True))  # type: ignore[arg-type]  # b's new link
        assert changed.wait(2)
        time.sleep(1.3)
        assert hosts.gone() == {"agents/a"}  # a did not come back
        assert hosts.silent_since("agents/a") is None
    finally:
        hosts.undeclare()


def test_a_participant_cut_off_is_waited_for_and_a_world_back_lets_the_next_frame_skip_ticks(
        session: zenoh.Session) -> None:
    keys = Keys(rid("world-watch"))
    gone, back = threading.Event(), threading.Event()
    world = WorldWatch(session, keys, gone.set, lease_s=1.0, wait_s=1.5, on_back=back.set)
    try:
        world.heard_world()
        time.sleep(0.6)  # silent for more than half the lease
        world._on_token(token(keys, "world", "world", False))  # type: ignore[arg-type]
        assert world.silent_since("world/world") is not None and world.gone() == frozenset()
        assert not world.given_up()
        time.sleep(1.7)
        assert world.given_up()  # longer than it waits for the world
        world._on_token(token(keys, "world", "world", True))  # type: ignore[arg-type]
        assert back.is_set() and not gone.is_set() and not world.given_up()
    finally:
        world.undeclare()


def test_after_a_cut_a_lockstep_frame_may_skip_ticks_once() -> None:
    guard = TickGuard(STEP_NS, 2, lockstep=True)
    ids = [1, 2]
    assert guard.frame(5, 5 * STEP_NS, STEP_NS, True, ids) is None
    assert "follow one another" in (guard.frame(9, 9 * STEP_NS, STEP_NS, True, ids) or "")
    guard.allow_jump()
    assert guard.frame(9, 9 * STEP_NS, STEP_NS, True, ids) is None
    assert "follow one another" in (guard.frame(12, 12 * STEP_NS, STEP_NS, True, ids) or "")  # once
    guard.allow_jump()
    assert "already at tick 9" in (guard.frame(8, 8 * STEP_NS, STEP_NS, True, ids) or "")  # never back


def test_the_lease_outlasts_a_closing_links_stall_and_the_timeout() -> None:
    assert LEASE_S > LINGER_STALL_S
    assert lease_for(2.0) == LEASE_S
    assert lease_for(10.0) == pytest.approx(15.0) and lease_for(120.0) == pytest.approx(125.0)
    config = make_config(ZenohOptions(lease_s=20.0))
    assert json.loads(config.get_json("transport/link/tx/lease")) == 20_000
    assert json.loads(make_config(ZenohOptions()).get_json("transport/link/tx/lease")) == LEASE_S * 1000
    retry = json.loads(config.get_json("connect/retry"))
    assert retry["period_max_ms"] <= 1000  # a link back is found again within a second


def test_every_service_takes_a_lease_and_hands_it_on() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    options = options_from_args(parser.parse_args(["--lease", "15", "--listen", "tcp/127.0.0.1:7000"]))
    assert options.link_lease_s == 15.0
    assert options_from_args(parser.parse_args(options.to_args())) == options
    with pytest.raises(Exception, match="--lease 0.1"):
        options_from_args(parser.parse_args(["--lease", "0.1"]))


def test_a_reader_that_missed_a_cached_sample_gets_it_with_its_attachment() -> None:
    """What a link closed by its lease lost comes again from the publisher's cache (here: a reader that
    was not there when it was published)."""
    endpoint = loopback_endpoint(free_port())
    publishing = open_session(ZenohOptions(listen=(endpoint,)))
    reading = open_session(ZenohOptions(connect=(endpoint,)))
    key = f"utsim/{rid('cache')}/world/state"
    got: list[tuple[bytes, bytes | None]] = []
    arrived = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        got.append((sample.payload.to_bytes(), sample.attachment.to_bytes() if sample.attachment else None))
        arrived.set()

    try:
        pub = cached_publisher(publishing, key)
        pub.put(b"frame 1", attachment=b"t1")
        pub.put(b"frame 2", attachment=b"t2")
        time.sleep(0.3)
        sub = subscriber(reading, key, on_sample)
        assert arrived.wait(5)
        time.sleep(0.3)
        assert got == [(b"frame 2", b"t2")]  # the newest, once
        pub.put(b"frame 3", attachment=b"t3")
        deadline = time.monotonic() + 5
        while len(got) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert got == [(b"frame 2", b"t2"), (b"frame 3", b"t3")]
        sub.undeclare()
        pub.undeclare()
    finally:
        reading.close()
        publishing.close()


def test_a_token_gone_right_after_a_beat_is_a_participant_that_left_even_in_a_long_lockstep_wait(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No sample of the run for longer than half a lease (the lockstep waited for someone else), but its beats
    came: when its token goes it has left (crashed), and nobody waits the answer timeout for it."""
    from utsim.participant import declare_alive

    monkeypatch.setattr(utsim.participant, "TOKEN_GRACE_S", 0.2)
    endpoint = loopback_endpoint(free_port())
    host_side = open_session(ZenohOptions(listen=(endpoint,)))
    watching = open_session(ZenohOptions(connect=(endpoint,)))
    keys = Keys(rid("beats"))
    changed = threading.Event()
    hosts = Presence(watching, keys, "agents", changed.set, lease_s=4.0)
    try:
        alive = declare_alive(host_side, keys, "agents", "h1")
        hosts.heard("agents/h1")  # its first answer
        time.sleep(2.6)  # silent (no sample) for more than half the lease, beating every second
        alive.undeclare()  # its token goes, as when the process dies
        deadline = time.monotonic() + 5
        while "agents/h1" not in hosts.gone() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert hosts.gone() == {"agents/h1"} and hosts.silent_since("agents/h1") is None
    finally:
        hosts.undeclare()
        watching.close()
        host_side.close()


def test_after_the_end_the_world_waits_for_one_cut_off_up_to_the_timeout_and_for_one_leaving_briefly() -> None:
    """`Departures` at an end at t=100 s, with 3 s of silence for a cut, 4 s to leave and a 12 s answer timeout."""
    end = 100.0

    def fresh() -> Departures:
        return Departures(since=end, leave_s=4.0, silence_s=3.0, answer_timeout_s=12.0)

    left = fresh()
    assert not left.waiting_for("a", end + 0.1, end, gone=True)  # its token went: it left
    healthy = fresh()  # beating, but not gone (yet)
    assert healthy.waiting_for("a", end + 3.9, end + 3.5, gone=False)
    assert not healthy.waiting_for("a", end + 4.1, end + 4.0, gone=False) and not healthy.cut
    cut = fresh()  # silent since 5 s before the end
    assert cut.waiting_for("a", end, end - 5.0, gone=False) and cut.cut == {"a"}
    assert cut.waiting_for("a", end + 6.9, end - 5.0, gone=False)  # longer than a leaver is waited for
    assert not cut.waiting_for("a", end + 7.1, end - 5.0, gone=False)  # the timeout since it was last heard
    back = fresh()
    assert back.waiting_for("a", end + 1.0, end - 5.0, gone=False)
    assert back.waiting_for("a", end + 8.0, end + 8.0, gone=False)  # heard again at 108 s, past a leaver's 4 s
    assert back.waiting_for("a", end + 11.9, end + 11.0, gone=False)
    assert not back.waiting_for("a", end + 12.1, end + 12.0, gone=False)  # 4 s to fetch its RunEnd and leave
    assert not back.waiting_for("a", end + 12.2, end + 12.0, gone=True)
    late = fresh()  # cut 1 s before the end: not silent yet when it ends, cut off once it has been
    assert late.waiting_for("a", end + 1.0, end - 1.0, gone=False) and not late.cut
    assert late.waiting_for("a", end + 5.0, end - 1.0, gone=False) and late.cut == {"a"}
    assert not late.waiting_for("a", end + 11.1, end - 1.0, gone=False)
