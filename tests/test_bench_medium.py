"""benchmarks/medium_delivery.py smoke: its deliveries are the neighbours an independent k-d tree finds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import ROOT
from scipy.spatial import KDTree

SCRIPT = ROOT / "benchmarks" / "medium_delivery.py"
UAVS = 300
TX_RANGE_M = 100.0
KEYS = {"uavs", "side_m", "hosts", "fading", "slot_capacity", "repeat", "machine", "ranges"}
RANGE_KEYS = {"tx_range_m", "messages_per_tick", "neighbours_per_uav", "deliveries_per_tick", "congested_per_tick",
              "deliver_ms", "encode_ms", "tick_ms", "idle_tick_ms", "deliveries_per_s", "realtime_margin"}


def neighbours_in_range(positions_m: np.ndarray, range_m: float) -> np.ndarray:
    """(N,) other UAVs within `range_m` of each UAV, from the unordered pairs of a k-d tree."""
    pairs = KDTree(positions_m.astype(np.float64)).query_pairs(range_m, output_type="ndarray")
    return np.bincount(pairs.ravel(), minlength=len(positions_m))


@pytest.mark.parametrize("slot_capacity", [0, 5])
def test_the_medium_benchmark_delivers_to_every_neighbour_in_range(tmp_path: Path, slot_capacity: int) -> None:
    positions = tmp_path / "positions.npy"
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--uavs", str(UAVS), "--tx-range", f"{TX_RANGE_M:g}", "--hosts", "2",
         "--slot-capacity", str(slot_capacity), "--repeat", "2", "--idle-repeat", "5", "--json",
         "--save-positions", str(positions)],
        capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert KEYS <= set(figures) and figures["uavs"] == UAVS and figures["hosts"] == 2
    (row,) = figures["ranges"]
    assert RANGE_KEYS <= set(row) and row["tx_range_m"] == TX_RANGE_M and row["messages_per_tick"] == UAVS

    xyz = np.load(positions)
    assert xyz.shape == (UAVS, 3)
    side_m = figures["side_m"]
    assert np.abs(xyz[:, :2]).max() <= side_m / 2 and 30.0 <= xyz[:, 2].min() and xyz[:, 2].max() <= 60.0
    heard = neighbours_in_range(xyz, TX_RANGE_M)
    assert row["neighbours_per_uav"] == pytest.approx(heard.mean(), abs=0.01)
    # each receiver decodes at most `slot_capacity` of the broadcasts it hears (0: all of them)
    decoded = np.minimum(heard, slot_capacity) if slot_capacity else heard
    assert row["deliveries_per_tick"] > 0
    assert row["deliveries_per_tick"] == int(decoded.sum())
    assert row["congested_per_tick"] == int(heard.sum() - decoded.sum())
    assert row["deliver_ms"] > 0 and row["encode_ms"] > 0 and row["realtime_margin"] > 0
