"""Calling a sense-and-avoid algorithm at its rate and applying its correction to the desired velocity.

The agent host hands every StateFrame (ground truth of all UAVs) to :meth:`AvoidanceRunner.see`;
the autopilots call :meth:`AvoidanceRunner.correct` from guidance each tick. At the
algorithm's rate the runner lets the sensor model look, builds the :class:`Situation` and
calls the algorithm; between calls the last correction holds. The correction is added only
to rows flying in a position or velocity mode, and the result is capped at each UAV's
maximum speed.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from agents.avoidance.protocol import Advisory, Avoidance, Correction, OwnState, Situation
from agents.avoidance.sensors import OBJECT_ID_BASE, MovingObjects, Sensed, SensorModel
from agents.comms.received import ReceivedTable
from agents.core.nav import POSITION_MODES, Mode, Nav
from agents.errors import AgentError
from utsim import messages
from utsim.scenario.model import PassiveObject, Uav

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 10.0


class AvoidanceRunner:
    """One host's sense-and-avoid: sensor model, algorithm, rate, the correction held between calls."""

    def __init__(self, algorithm: Avoidance, uavs: Sequence[Uav], name: str = "", rate_hz: float = 0.0,
                 objects: Sequence[PassiveObject] = (), all_uavs: Sequence[Uav] = (), seed: int = 0,
                 sensors: SensorModel | None = None) -> None:
        ordered = sorted(uavs, key=lambda u: u.id)
        self.algorithm = algorithm
        self.name = name or getattr(algorithm, "__name__", type(algorithm).__name__)
        rate = rate_hz or float(getattr(algorithm, "rate_hz", 0.0) or DEFAULT_RATE_HZ)
        if not rate > 0:
            raise AgentError(f"avoidance {self.name}: rate must be positive, got {rate}")
        self.period_ns = int(round(1e9 / rate))
        self.ids = np.array([u.id for u in ordered], dtype=np.uint32)
        self.names = tuple(u.name for u in ordered)
        self.radius_m = np.array([u.type.radius_m for u in ordered], dtype=np.float64)
        self.priority = np.array([u.type.priority for u in ordered], dtype=np.uint32)
        self.max_speed_mps = np.array([u.type.max_speed_mps for u in ordered], dtype=np.float64)
        self.sensors = sensors or SensorModel.for_types(self.ids, [u.type for u in ordered],
                                                        seed=int(seed))
        self.movers = MovingObjects(objects)
        known = {int(u.id): u.type.radius_m for u in (all_uavs or ordered)}
        known.update({int(OBJECT_ID_BASE + i): float(max(objects[int(i)].half_extents)) for i in self.movers.indexes})
        order = sorted(known)
        self.known_ids = np.array(order, dtype=np.int64)
        self.known_radius_m = np.array([known[i] for i in order], dtype=np.float64)
        self.correction = np.zeros((self.ids.size, 3))
        """(N, 3) m/s: the last correction, held until the next call."""
        self.next_call_ns: int | None = None
        self.calls = 0
        self.failures = 0
        """Calls that raised or returned the wrong shape (logged once)."""
        self.events: list[messages.Event] = []
        self.truth: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """(ids, positions, velocities) of every UAV in the last frame seen."""

    def see(self, ids: np.ndarray, position: np.ndarray, velocity: np.ndarray, status: np.ndarray) -> None:
        """Ground truth of all UAVs of the run (a StateFrame's columns); lost UAVs are not there to see."""
        present = (np.asarray(status) & messages.LOST) == 0
        self.truth = (np.asarray(ids)[present].astype(np.int64), np.asarray(position)[present].astype(np.float64),
                      np.asarray(velocity)[present].astype(np.float64))

    def correct(self, desired: np.ndarray, position: np.ndarray, velocity: np.ndarray, nav: Nav,
                received: ReceivedTable, sim_time_ns: int) -> np.ndarray:
        """(N, 3) m/s: `desired` plus the algorithm's correction on the active rows, capped at max speed."""
        active = nav.flying() & (np.isin(nav.mode, POSITION_MODES) | (nav.mode == Mode.VELOCITY) | (nav.mode == Mode.ORBIT))
        if self.next_call_ns is None or sim_time_ns >= self.next_call_ns:
            self.next_call_ns = sim_time_ns + self.period_ns
            self._call(desired, position, velocity, nav, received, sim_time_ns, active)
        if not active.any() or not self.correction.any():
            return desired
        out = desired.copy()
        out[active] += self.correction[active]
        speed = np.linalg.norm(out, axis=1)
        over = speed > self.max_speed_mps
        if over.any():
            out[over] *= (self.max_speed_mps[over] / speed[over])[:, None]
        return out

    def drain_events(self) -> list[messages.Event]:
        events, self.events = self.events, []
        return events

    def _call(self, desired: np.ndarray, position: np.ndarray, velocity: np.ndarray, nav: Nav,
              received: ReceivedTable, sim_time_ns: int, active: np.ndarray) -> None:
        own = OwnState(self.ids, position, velocity, self.radius_m, self.priority, self.max_speed_mps, active,
                       sim_time_ns)
        situation = Situation(own, self._look(position, velocity, active, sim_time_ns), received, nav.target.copy(),
                              desired.copy(), self.known_ids, self.known_radius_m)
        try:
            result = self.algorithm(situation)
            advisories: list[Advisory] = []
            if isinstance(result, Correction):
                advisories = result.advisories
                result = result.velocity
            value = np.asarray(result, dtype=np.float64)
            if value.shape != (self.ids.size, 3):
                raise AgentError(f"avoidance {self.name} returned an array of shape {value.shape}; "
                                 f"expected ({self.ids.size}, 3) m/s (one row per UAV of the host)")
        except Exception as exc:  # a plug-in's failure must not stop the host: no correction this time
            self.failures += 1
            if self.failures == 1:
                log.exception("avoidance %s failed (%s); its UAVs fly uncorrected while it fails", self.name, exc)
            self.correction = np.zeros((self.ids.size, 3))
            return
        if not np.isfinite(value).all():
            log.warning("avoidance %s returned non-finite corrections: those rows get none", self.name)
            value = np.where(np.isfinite(value), value, 0.0)
        self.correction = value
        self.calls += 1
        for advisory in advisories:
            self.events.append(messages.Event(kind=messages.EventKind.EVENT_AVOIDANCE, uav=int(self.ids[advisory.row]),
                                              uav_name=self.names[advisory.row], other=str(advisory.intruder or ""),
                                              detail=f"{self.name}: {advisory.what}",
                                              position=messages.vec3(position[advisory.row])))

    def _look(self, position: np.ndarray, velocity: np.ndarray, active: np.ndarray, sim_time_ns: int) -> Sensed:
        ids, pos, vel = self.truth if self.truth is not None else (self.ids.astype(np.int64), position, velocity)
        is_uav = np.ones(ids.size, dtype=bool)
        if len(self.movers):
            mpos, mvel = self.movers.state(sim_time_ns * 1e-9)
            ids = np.concatenate([ids, self.movers.ids])
            pos, vel = np.vstack([pos, mpos]), np.vstack([vel, mvel])
            is_uav = np.concatenate([is_uav, np.zeros(len(self.movers), dtype=bool)])
        return self.sensors.look(position, velocity, ids, pos, vel, is_uav, active)

