"""Latency: a per-message delay (fixed plus per distance) before a delivery is handed over.

A link whose delay spans more ticks than the pipeline's own is held and handed over
in the batch of the tick it falls due.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from utsim.messages import Transmissions


@dataclass(frozen=True)
class Latency:
    fixed_s: float = 0.0
    per_km_s: float = 0.0

    def extra_ticks(self, distance_m: np.ndarray, step_s: float) -> np.ndarray:
        """(L,) whole ticks each link waits beyond the tick it is handled in."""
        delay = self.fixed_s + self.per_km_s * np.asarray(distance_m, float) / 1000.0
        if not delay.size or delay.max() <= 0:
            return np.zeros(delay.size, np.int64)
        return np.maximum(np.ceil(delay / step_s - 1e-9).astype(np.int64) - 1, 0)


@dataclass
class Held:
    """Deliveries waiting for their tick: due tick -> list of (message, receiver id) arrays."""

    due: dict[int, list[tuple[Transmissions, np.ndarray, np.ndarray]]] = field(
        default_factory=lambda: defaultdict(list))

    def hold(self, tick: int, messages: Transmissions, message_index: np.ndarray, receiver_ids: np.ndarray) -> None:
        self.due[tick].append((messages, message_index, receiver_ids))

    def release(self, tick: int) -> list[tuple[Transmissions, np.ndarray, np.ndarray]]:
        return self.due.pop(tick, [])

    def __len__(self) -> int:
        return sum(len(v) for v in self.due.values())

