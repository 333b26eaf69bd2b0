"""A closed loop for avoidance tests: autopilots, the world's vehicles (world.flight), a disk-range medium."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agents.autopilot import Autopilots
from agents.avoidance.runner import AvoidanceRunner
from agents.comms.rows import Observation
from helpers import PointMassWorld
from utsim import messages
from utsim.plugins import AVOIDANCE_GROUP, load
from utsim.scenario import Uav, UavType, parse_action
from utsim.scenario.model import AlgorithmRef, PassiveObject
from utsim.scenario.values import Source

STEP_NS = 20_000_000
DT_S = STEP_NS * 1e-9
SOURCE = Source("test.xml", 1)


def uav(uav_id: int, position: Sequence[float], commands: Sequence[str], kind: UavType = UavType()) -> Uav:
    x, y, z = (float(p) for p in position)
    return Uav(uav_id, f"uav {uav_id}", kind, (x, y, z), (0.0, 0.0, 0.0),
               tuple(parse_action(c, SOURCE) for c in commands), SOURCE)


def with_avoidance(uavs: Sequence[Uav], name: str, objects: Sequence[PassiveObject] = (), seed: int = 0,
                   **params: str) -> Autopilots:
    pilots = Autopilots.for_uavs(uavs, int(1e9))
    if name:
        algorithm = load(AlgorithmRef(name=name, params=tuple(params.items())), AVOIDANCE_GROUP)
        pilots.avoidance = AvoidanceRunner(algorithm, uavs, name, objects=objects, seed=seed)
    return pilots


class Loop:
    """Point masses flown by `pilots`; every transmission reaches every other UAV within its tx range."""

    def __init__(self, pilots: Autopilots, uavs: Sequence[Uav]) -> None:
        self.pilots = pilots
        ordered = sorted(uavs, key=lambda u: u.id)
        self.vehicles = PointMassWorld(ordered)
        self.position, self.velocity = self.vehicles.position, self.vehicles.velocity
        self.radius = np.array([u.type.radius_m for u in ordered])
        self.tx_range = np.array([u.type.tx_range_m for u in ordered])
        self.ids = np.array([u.id for u in ordered], dtype=np.uint32)
        self.tick = 0
        self.min_gap_m = np.inf
        """Smallest centre distance minus the two radii seen between any two UAVs."""
        self.track: list[np.ndarray] = []

    def run(self, seconds: float) -> Loop:
        for _ in range(int(round(seconds / DT_S))):
            self.step()
        return self

    def step(self) -> None:
        f = self.vehicles.fleet
        status = np.where(self.position[:, 2] > 0, messages.AIRBORNE, 0).astype(np.uint32)
        obs = Observation(self.tick, self.tick * STEP_NS, STEP_NS, self.position.copy(), self.velocity.copy(), status,
                          None, f.yaw_rad.copy(), f.thrust_mean_n.copy())
        command = self.pilots.step(obs)
        self._deliver(command.transmissions)
        self.vehicles.apply(command)
        self.tick += 1
        self.track.append(self.position.copy())
        if self.ids.size > 1:
            d = np.linalg.norm(self.position[:, None] - self.position[None], axis=2)
            gap = d - (self.radius[:, None] + self.radius[None])
            np.fill_diagonal(gap, np.inf)
            self.min_gap_m = min(self.min_gap_m, float(gap.min()))

    @property
    def collided(self) -> bool:
        return self.min_gap_m < 0.0

    def _deliver(self, sent: messages.Transmissions) -> None:
        if not sent:
            return
        receivers, index = [], []
        for k, msg in enumerate(sent):
            here = np.array([msg.position.x, msg.position.y, msg.position.z])
            row = int(np.searchsorted(self.ids, msg.sender))
            reach = np.linalg.norm(self.position - here, axis=1) <= self.tx_range[row]
            for rid in self.ids[reach]:
                if rid != msg.sender:
                    receivers.append(int(rid))
                    index.append(k)
        self.pilots.receive(messages.DeliveryBatch(self.tick, "agents", np.array(receivers, dtype=np.uint32),
                                                   np.array(index, dtype=np.uint32), sent))
