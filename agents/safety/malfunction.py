"""Injected equipment malfunctions: when each UAV of a host fails, from the scenario.

A malfunction with a time strikes its UAV (or every UAV) at that sim time; one with a
rate strikes each UAV at an exponentially distributed time with that many failures per
hour of sim time, drawn from a generator seeded by (run seed, UAV id, the malfunction's
index), so the same seed gives the same failures however the fleet is split over hosts.
Each UAV fails at most once per malfunction entry, in flight: a strike that comes while
its UAV is on the ground waits until it flies.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.core.commands import CommandHandler
from agents.core.nav import Driver
from utsim.clock import s_to_ns
from utsim.scenario.model import Malfunction

log = logging.getLogger(__name__)

_RNG_TAG = 0x4641554C  # "FAUL"


@dataclass(frozen=True)
class Strike:
    time_ns: int
    row: int
    malfunction: Malfunction


class Malfunctions:
    """The strikes due for the UAVs `ids` (rows in order), soonest first."""

    def __init__(self, ids: np.ndarray, malfunctions: Sequence[Malfunction], seed: int) -> None:
        strikes = []
        for index, fault in enumerate(malfunctions):
            for row, uav in enumerate(np.asarray(ids).tolist()):
                if fault.uav and fault.uav != uav:
                    continue
                if fault.time_s is not None:
                    at_s = fault.time_s
                else:
                    rng = np.random.default_rng([int(seed), int(uav), _RNG_TAG, index])
                    at_s = float(rng.exponential(3600.0 / fault.rate_per_h))
                strikes.append(Strike(s_to_ns(at_s), row, fault))
        self.strikes = sorted(strikes, key=lambda s: (s.time_ns, s.row))

    def due(self, now_ns: int) -> list[Strike]:
        """The strikes whose time has come, removed."""
        if not self.strikes or self.strikes[0].time_ns > now_ns:
            return []
        count = 0
        while count < len(self.strikes) and self.strikes[count].time_ns <= now_ns:
            count += 1
        due, self.strikes = self.strikes[:count], self.strikes[count:]
        return due

    def defer(self, strikes: list[Strike]) -> None:
        """Put strikes back, due again at once (their times have passed): for UAVs not flying yet."""
        self.strikes = strikes + self.strikes

    def strike(self, now_ns: int, handler: CommandHandler) -> list[tuple[int, str]]:
        """The malfunctions due now, on the UAVs in flight (the others wait for their flight): the scenario's
        response (return to launch, land, or continue) and the (row, reason) of each emergency it raises."""
        nav = handler.nav
        waiting, raised = [], []
        for strike in self.due(now_ns):
            row, fault = strike.row, strike.malfunction
            if nav.collided[row]:
                continue
            if not (nav.powered[row] and nav.armed[row] and nav.airborne[row]):
                waiting.append(strike)  # strikes in flight
                continue
            what = fault.what or "equipment malfunction"
            if fault.response != "continue":
                nav.failsafe[row] = True
                nav.driver[row] = Driver.OPERATOR
                if fault.response == "returnToLaunch":
                    handler.return_to_launch(row)
                else:
                    handler.land(row)
            reason = f"malfunction: {what}: {fault.response}"
            log.warning("uav %d: %s", handler.uid(row), reason)
            raised.append((row, reason))
        if waiting:
            self.defer(waiting)
        return raised
