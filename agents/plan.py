"""The flight plan: each UAV runs its UTSim command list in order.

State is struct-of-arrays, one row per UAV. Whether the running command is over is
checked for every UAV at once each tick; per-UAV Python runs only for the rows whose
command just ended, to start the next one.

Commands are instant (setSpeed, powerOn, powerOff: applied, and the next one starts
in the same tick) or lasting (move, takeoff, land, wait: they end on a condition
checked from the next tick on):

==========  =================================================================
move        ends within ARRIVE_DISTANCE_M of the target and slower than
            ARRIVE_SPEED_MPS; the UAV then holds the target
takeoff     climbs vertically to the altitude (metres above the ground z = 0);
            ends as move does
land        descends vertically; ends when the world reports the UAV not
            AIRBORNE; the motors then idle (zero force, still powered)
wait        holds position (or stays idle on the ground) for its seconds of
            sim time
==========  =================================================================
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from enum import IntEnum

import numpy as np

from agents.errors import AgentError
from agents.fleet import Fleet
from utsim import messages
from utsim.clock import s_to_ns
from utsim.scenario import Action, Land, Move, PowerOff, PowerOn, SetSpeed, TakeOff, Wait

log = logging.getLogger(__name__)

DEFAULT_CRUISE_MPS = 5.0
"""Cruise speed until a setSpeed, m/s."""
ARRIVE_DISTANCE_M = 0.3
ARRIVE_SPEED_MPS = 0.3


class Mode(IntEnum):
    """What the controller does with a UAV."""

    HOLD = 0     # hover at `target`
    MOVE = 1     # fly to `target`
    TAKEOFF = 2  # climb vertically to `target`
    LAND = 3     # sink vertically above `target` x, y to the ground
    IDLE = 4     # zero force: landed, or powered off


POSITION_MODES = (Mode.HOLD, Mode.MOVE, Mode.TAKEOFF)
"""Modes that steer toward `target`."""


class Until(IntEnum):
    """What ends the command a UAV runs."""

    NOTHING = 0   # no command running: the plan is finished (or the UAV collided)
    ARRIVED = 1   # near `target` and slow
    GROUNDED = 2  # the world reports the UAV not airborne
    TIME = 3      # sim time reaches `wait_until_ns`


class Plan:
    """Command sequencing for N UAVs (rows in the order of `fleet.ids`)."""

    def __init__(self, fleet: Fleet, actions: Sequence[Sequence[Action]], powered: np.ndarray,
                 cruise_mps: float = DEFAULT_CRUISE_MPS) -> None:
        n = fleet.size
        if len(actions) != n or powered.shape != (n,):
            raise AgentError(f"plan for {n} UAVs given {len(actions)} command lists and {powered.shape} powered flags")
        self.fleet = fleet
        self.actions: tuple[tuple[Action, ...], ...] = tuple(tuple(a) for a in actions)
        self.length = np.array([len(a) for a in self.actions], dtype=np.int64)
        self.next_index = np.zeros(n, dtype=np.int64)
        """(N,) index of the next command to start."""
        self.mode = np.where(powered, Mode.HOLD, Mode.IDLE).astype(np.uint8)
        """(N,) Mode."""
        self.until = np.full(n, Until.NOTHING, dtype=np.uint8)
        """(N,) Until: the end condition of the running command."""
        self.target = np.zeros((n, 3))
        """(N, 3) metres, world frame: the point held, flown to, or landed under."""
        self.cruise_mps = np.minimum(cruise_mps, fleet.max_speed_mps)
        """(N,) m/s, speed cap of moves and holds."""
        self.wait_until_ns = np.zeros(n, dtype=np.int64)
        """(N,) sim time a running wait ends, ns."""
        self.powered = powered.astype(bool).copy()
        """(N,) motors may run."""
        self.collided = np.zeros(n, dtype=bool)
        """(N,) removed from the sky by the world."""
        self.started = False

    @property
    def size(self) -> int:
        return int(self.length.size)

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: command list exhausted, or collided."""
        finished: np.ndarray = (self.until == Until.NOTHING) & (self.next_index >= self.length)
        done: np.ndarray = self.collided | finished
        return done

    def update(self, position: np.ndarray, velocity: np.ndarray, status: np.ndarray, sim_time_ns: int) -> None:
        """Advance the plans to this tick.

        position, velocity: (N, 3) metres, m/s; status: (N,) world StatusBit flags.
        The first call takes `position` as the initial hold point and starts every plan.
        """
        hit = ((status & messages.COLLIDED) != 0) & ~self.collided
        for row in np.flatnonzero(hit):
            log.info("uav %d collided: stops its plan", self.fleet.ids[row])
        self.collided |= hit
        self.mode[hit] = Mode.IDLE
        self.until[hit] = Until.NOTHING
        if not self.started:
            self.started = True
            self.target[:] = position
            rows = np.flatnonzero(~self.collided)
            ended = False
        else:
            rows = np.flatnonzero(self._ended(position, velocity, status, sim_time_ns) & ~self.collided)
            ended = True
        for row in rows:
            self._advance(int(row), position, status, sim_time_ns, ended)

    def _ended(self, position: np.ndarray, velocity: np.ndarray, status: np.ndarray, sim_time_ns: int) -> np.ndarray:
        """(N,) bool: rows whose running command is over at this tick."""
        near = np.linalg.norm(self.target - position, axis=1) < ARRIVE_DISTANCE_M
        slow = np.linalg.norm(velocity, axis=1) < ARRIVE_SPEED_MPS
        arrived = (self.until == Until.ARRIVED) & near & slow
        grounded = (self.until == Until.GROUNDED) & ((status & messages.AIRBORNE) == 0)
        timed = (self.until == Until.TIME) & (self.wait_until_ns <= sim_time_ns)
        ended: np.ndarray = arrived | grounded | timed
        return ended

    def _advance(self, row: int, position: np.ndarray, status: np.ndarray, now_ns: int, ended: bool) -> None:
        """End row's running command and start commands until a lasting one runs or the list is done."""
        if ended:
            mode = Mode(self.mode[row])
            if mode in (Mode.MOVE, Mode.TAKEOFF):
                self.mode[row] = Mode.HOLD
            elif mode == Mode.LAND:
                self.mode[row] = Mode.IDLE
        self.until[row] = Until.NOTHING
        actions = self.actions[row]
        while self.next_index[row] < len(actions):
            action = actions[self.next_index[row]]
            self.next_index[row] += 1
            log.debug("uav %d: %s (%s)", self.fleet.ids[row], action.text, action.source)
            if self._start(row, action, position[row], bool(status[row] & messages.AIRBORNE), now_ns):
                return
        log.info("uav %d: plan done", self.fleet.ids[row])

    def _start(self, row: int, action: Action, position: np.ndarray, airborne: bool, now_ns: int) -> bool:
        """Apply `action` to `row`; True if it lasts (the row then waits for its end condition)."""
        uav = int(self.fleet.ids[row])
        match action:
            case SetSpeed(speed_mps=speed):
                cap = float(self.fleet.max_speed_mps[row])
                if speed > cap:
                    log.warning("uav %d: %s above max speed, flying %.1f m/s (%s)", uav, action.text, cap,
                                action.source)
                self.cruise_mps[row] = min(speed, cap)
                return False
            case PowerOn():
                self.powered[row] = True
                if self.mode[row] == Mode.IDLE and airborne:
                    self.mode[row] = Mode.HOLD
                    self.target[row] = position
                return False
            case PowerOff():
                self.powered[row] = False
                self.mode[row] = Mode.IDLE
                return False
            case Move(target=target):
                self._fly(row, np.asarray(target, dtype=float), Mode.MOVE, action)
                return True
            case TakeOff(altitude_m=altitude):
                self._fly(row, np.array([position[0], position[1], altitude]), Mode.TAKEOFF, action)
                return True
            case Land():
                self.mode[row] = Mode.LAND
                self.until[row] = Until.GROUNDED
                self.target[row] = (position[0], position[1], 0.0)
                self._check_powered(row, action)
                return True
            case Wait(seconds=seconds):
                self.until[row] = Until.TIME
                self.wait_until_ns[row] = now_ns + s_to_ns(seconds)
                return True
        raise AgentError(f"{action.source}: uav {uav}: the agents cannot run {action.text!r}")

    def _fly(self, row: int, target: np.ndarray, mode: Mode, action: Action) -> None:
        top = float(self.fleet.max_elevation_m[row])
        if not 0.0 <= target[2] <= top:
            log.warning("uav %d: %s: altitude %.1f m kept within 0..%.1f m (%s)", self.fleet.ids[row],
                        action.text, target[2], top, action.source)
            target[2] = min(max(target[2], 0.0), top)
        self.target[row] = target
        self.mode[row] = mode
        self.until[row] = Until.ARRIVED
        self._check_powered(row, action)

    def _check_powered(self, row: int, action: Action) -> None:
        if not self.powered[row]:
            log.warning("uav %d: %s while powered off: it will not move until powerOn (%s)",
                        self.fleet.ids[row], action.text, action.source)
