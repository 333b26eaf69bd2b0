"""Strategic deconfliction (uspace.deconfliction): operational intents as 4D volumes, first come first served.

Closed form: A flies from (-100, 0) to (100, 0) and B from (0, -100) to (0, 100), both 30 m up
at 10 m/s from t = 0, so both are over the origin at 10 s. Cut in pieces of 10 s, each intent
has two volumes, flown over [0, 10] and [10, 20] s, widened by a 2 s time buffer to [-2, 12]
and [8, 22] (and by 10 m horizontally, 5 m vertically). Every volume of one meets every volume
of the other at the origin, so B's delay d is cleared only when its first volume starts after
A's last ends: -2 + d >= 22, d = 24 s exactly (A's 20 s of flight and both time buffers).
"""

from __future__ import annotations

import numpy as np

from uspace.deconfliction import EMERGENCY, Authority, intent_of_legs, least_delay

SPEED, BUFFER_M, VERTICAL_M, TIME_S = 10.0, 10.0, 5.0, 2.0


def crossing(name: str, start: tuple[float, float], end: tuple[float, float], z: float = 30.0, start_s: float = 0.0,
             latest_s: float = float("inf"), priority: int = 0):  # type: ignore[no-untyped-def]
    points = np.array([[*start, z], [*end, z]])
    return intent_of_legs(name, points, SPEED, start_s, BUFFER_M, VERTICAL_M, TIME_S, piece_s=10.0,
                          priority=priority, latest_start_s=latest_s)


A = crossing("A", (-100.0, 0.0), (100.0, 0.0))
B = crossing("B", (0.0, -100.0), (0.0, 100.0))


def test_the_intent_of_a_leg_is_its_pieces_widened_by_the_buffers() -> None:
    assert [(v.start_s, v.end_s) for v in A.volumes] == [(-2.0, 12.0), (8.0, 22.0)]
    assert [(v.a[0], v.b[0], v.floor_m, v.ceiling_m, v.radius_m) for v in A.volumes] == [
        (-100.0, 0.0, 25.0, 35.0, 10.0), (0.0, 100.0, 25.0, 35.0, 10.0)]


def test_two_intents_over_one_point_at_one_time_the_second_is_delayed_exactly_to_clear_the_buffers() -> None:
    authority = Authority()
    first, second = authority.decide(A), authority.decide(B)
    assert first.approved and first.delay_s == 0.0
    assert second.approved and second.delay_s == 24.0 and second.why == "after A"
    assert second.intent is not None and second.intent.volumes[0].start_s == 22.0 == A.volumes[-1].end_s


def test_a_third_that_cannot_be_fitted_before_its_latest_start_is_rejected_and_fits_with_more_time() -> None:
    authority = Authority()
    authority.decide(A)
    authority.decide(B)  # over the origin from 22 s (its volumes [22, 36] and [32, 46])
    late = crossing("C", (100.0, 0.0), (-100.0, 0.0), latest_s=30.0)  # the other way along A's line
    refused = authority.decide(late)
    assert not refused.approved and "30 s" in refused.why and refused.intent is None
    fits = authority.decide(crossing("C", (100.0, 0.0), (-100.0, 0.0), latest_s=60.0))
    assert fits.approved and fits.delay_s == 48.0  # after B's last volume ends at 46: -2 + 48 = 46


def test_intents_apart_in_height_or_in_time_are_approved_as_asked() -> None:
    authority = Authority()
    authority.decide(A)
    high = authority.decide(crossing("high", (0.0, -100.0), (0.0, 100.0), z=41.0))  # bands 25-35 and 36-46
    later = authority.decide(crossing("later", (0.0, -100.0), (0.0, 100.0), start_s=24.0))  # from 22 s on
    assert (high.approved, high.delay_s, later.approved, later.delay_s) == (True, 0.0, True, 0.0)


def test_an_emergency_is_approved_as_asked_naming_the_flights_it_meets_and_a_release_frees_the_sky() -> None:
    authority = Authority()
    authority.decide(A)
    urgent = authority.decide(crossing("E", (0.0, -100.0), (0.0, 100.0), priority=EMERGENCY))
    assert urgent.approved and urgent.delay_s == 0.0 and urgent.bumps == ("A",)
    authority.release("A")
    authority.release("E")
    assert authority.decide(B).delay_s == 0.0


def test_the_same_submissions_give_the_same_decisions() -> None:
    def run() -> list[object]:
        authority = Authority()
        for intent in (A, B, crossing("C", (100.0, 0.0), (-100.0, 0.0), latest_s=30.0)):
            authority.decide(intent)
        return list(authority.decisions)

    assert run() == run()


def test_the_least_delay_skips_every_forbidden_interval_and_may_touch_one() -> None:
    assert least_delay([(-5.0, 3.0, "x"), (2.0, 7.0, "y"), (7.0, 9.0, "z")], 100.0) == (7.0, "y")  # touches z
    assert least_delay([(-5.0, 3.0, "x"), (6.5, 9.0, "z"), (2.0, 7.0, "y")], 100.0) == (9.0, "z")
    assert least_delay([(0.0, 5.0, "x")], 100.0) == (0.0, "")  # a window may end as another starts
    assert least_delay([(-1.0, 50.0, "x")], 10.0) == (None, "x")


def test_the_vectorized_segment_distances_equal_a_dense_sampling_of_the_segments() -> None:
    from uspace.deconfliction import segment_distances

    rng = np.random.default_rng(3)
    for _ in range(25):
        p, q = rng.uniform(-10, 10, 2), rng.uniform(-10, 10, 2)
        if rng.random() < 0.2:
            q = p.copy()  # a point
        ps, qs = rng.uniform(-10, 10, (20, 2)), rng.uniform(-10, 10, (20, 2))
        qs[:3] = ps[:3]  # points among them
        t = np.linspace(0.0, 1.0, 501)[:, None]
        mine = p + t * (q - p)
        reference = [np.min(np.hypot(*(mine[:, None, :] - (a + t * (b - a))[None, :, :]).transpose(2, 0, 1)))
                     for a, b in zip(ps, qs)]
        assert np.allclose(segment_distances(p, q, ps, qs), reference, atol=0.05)
