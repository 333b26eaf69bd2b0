"""The run's seal: only samples sealed for this run, unchanged, on their own key and time, are opened."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from utsim.errors import JoinError
from utsim.keys import Keys
from utsim.messages import RunEnd
from utsim.seal import SEALED_BYTES, NotOfRun, RunSeal, from_join
from utsim.zconfig import sim_time_attachment

KEYS = Keys("seal-test")
END = RunEnd(tick=279, sim_time_ns=27_900_000_000, reason="all UAVs done").SerializeToString()


def test_a_sealed_sample_opens_to_its_sim_time() -> None:
    seal = RunSeal.new()
    attachment = seal.attachment(KEYS.end, 27_900_000_000, END)
    assert len(attachment) == SEALED_BYTES and attachment[:8] == sim_time_attachment(27_900_000_000)
    assert seal.open(KEYS.end, END, attachment) == 27_900_000_000
    assert from_join(seal.secret).open(KEYS.end, END, attachment) == 27_900_000_000  # as a participant sees it


@pytest.mark.parametrize("forged, why", [
    (lambda s, other: (KEYS.end, END, other.attachment(KEYS.end, 27_900_000_000, END)), "seal does not check out"),
    (lambda s, other: (KEYS.end, b"", s.attachment(KEYS.end, 27_900_000_000, END)), "seal does not check out"),
    (lambda s, other: (KEYS.end, b"", None), "no attachment"),
    (lambda s, other: (KEYS.end, END, sim_time_attachment(27_900_000_000)), "8 attachment bytes"),
    (lambda s, other: (Keys("another-run").end, END, s.attachment(KEYS.end, 27_900_000_000, END)),
     "seal does not check out"),
    (lambda s, other: (KEYS.state, END, s.attachment(KEYS.end, 27_900_000_000, END)), "seal does not check out"),
    (lambda s, other: (KEYS.end, END, sim_time_attachment(1_000) + s.attachment(KEYS.end, 27_900_000_000, END)[8:]),
     "seal does not check out"),
], ids=["another run's", "emptied", "unsealed", "plain sim time", "other run id", "moved key", "moved time"])
def test_a_sample_not_sealed_for_this_run_as_it_is_is_refused(forged, why) -> None:  # type: ignore[no-untyped-def]
    seal = RunSeal.new()
    key, payload, attachment = forged(seal, RunSeal.new())
    with pytest.raises(NotOfRun, match=why):
        seal.open(key, payload, attachment)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_any_flipped_bit_of_the_payload_or_the_attachment_is_refused(data: st.DataObject) -> None:
    seal = RunSeal(bytes(range(32)))
    payload = data.draw(st.binary(min_size=1, max_size=200))
    attachment = seal.attachment(KEYS.state, data.draw(st.integers(0, 2**63 - 1)), payload)
    which = data.draw(st.sampled_from(["payload", "attachment"]))
    target = bytearray(payload if which == "payload" else attachment)
    bit = data.draw(st.integers(0, len(target) * 8 - 1))
    target[bit // 8] ^= 1 << (bit % 8)
    flipped = (bytes(target), attachment) if which == "payload" else (payload, bytes(target))
    with pytest.raises(NotOfRun):
        seal.open(KEYS.state, *flipped)


def test_a_join_reply_without_a_run_key_is_a_failed_join() -> None:
    with pytest.raises(JoinError, match="run key of 0 bytes"):
        from_join(b"")
