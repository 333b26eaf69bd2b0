"""The non-cooperative sensor model: range, field of view, noise and detection probability."""

from __future__ import annotations

import numpy as np
import pytest

from agents.avoidance.sensors import SensorModel, SensorParams
from utsim.scenario.model import UavType


def model(range_m: float = 20.0, fov_deg: float = 360.0, noise_m: float = 0.0, p: float = 1.0,
          seed: int = 0, n: int = 1) -> SensorModel:
    return SensorModel(np.arange(1, n + 1), np.full(n, range_m), np.full(n, fov_deg), np.full(n, noise_m),
                       np.full(n, p), seed)


EAST = np.array([[5.0, 0.0, 0.0]])
HERE = np.zeros((1, 3))


def look_at(sensor: SensorModel, points: np.ndarray, velocity: np.ndarray = EAST):
    ids = np.arange(100, 100 + len(points))
    return sensor.look(HERE, velocity, ids, points, np.zeros_like(points))


@pytest.mark.parametrize("distance_m, seen", [(19.99, True), (20.0, True), (20.01, False)])
def test_range_edge(distance_m: float, seen: bool) -> None:
    sensed = look_at(model(20.0), np.array([[0.0, distance_m, 0.0]]))
    assert (sensed.size == 1) is seen


@pytest.mark.parametrize("angle_deg, seen", [(0.0, True), (44.9, True), (45.1, False), (135.0, False),
                                             (-44.9, True), (180.0, False)])
def test_fov_edge(angle_deg: float, seen: bool) -> None:
    """A 90° sensor centred on the direction of flight (east) sees 45° either side."""
    a = np.radians(angle_deg)
    sensed = look_at(model(fov_deg=90.0), np.array([[10 * np.cos(a), 10 * np.sin(a), 0.0]]))
    assert (sensed.size == 1) is seen


def test_hovering_uav_sees_all_around_and_never_itself() -> None:
    sensor = model(fov_deg=10.0)
    points = np.array([[-10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    sensed = sensor.look(HERE, np.zeros((1, 3)), np.array([7, 1]), points, np.zeros((2, 3)))
    assert sensed.target.tolist() == [7]


def test_noise_statistics_with_fixed_seed() -> None:
    sensor = model(range_m=100.0, noise_m=0.5, seed=3)
    truth = np.tile([[10.0, 0.0, 0.0]], (4000, 1))
    sensed = look_at(sensor, truth)
    error = sensed.position - truth[0]
    assert sensed.size == 4000
    assert np.abs(error.mean(axis=0)).max() < 0.03
    assert error.std(axis=0) == pytest.approx([0.5, 0.5, 0.5], rel=0.05)


def test_p_detect_fraction_with_fixed_seed() -> None:
    sensor = model(range_m=100.0, p=0.3, seed=11)
    points = np.column_stack([np.linspace(1, 50, 5000), np.zeros(5000), np.zeros(5000)])
    fraction = look_at(sensor, points).size / 5000
    assert fraction == pytest.approx(0.3, abs=0.02)


def test_same_seed_same_detections_other_seed_others() -> None:
    points = np.random.default_rng(0).uniform(-30, 30, size=(300, 3))

    def run(seed: int):
        sensor = model(range_m=25.0, noise_m=0.2, p=0.5, seed=seed, n=3)
        own = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 0.0], [-5.0, 0.0, 1.0]])
        return [sensor.look(own, np.ones((3, 3)), np.arange(10, 310), points, np.zeros_like(points))
                for _ in range(3)]

    a, b, c = run(5), run(5), run(6)
    for x, y in zip(a, b):
        assert np.array_equal(x.target, y.target) and np.array_equal(x.row, y.row)
        assert np.array_equal(x.position, y.position)
    assert any(not np.array_equal(x.target, z.target) for x, z in zip(a, c))
    assert np.all(np.diff(a[0].row) >= 0), "detections come sorted by the looking row"


def test_defaults_follow_the_uav_type() -> None:
    assert SensorParams.of(UavType(sensing_range_m=33.0)) == SensorParams(33.0, 360.0, 0.0, 1.0)
    assert SensorParams.of(UavType(sensing_range_m=33.0, sensor_range_m=12.0, sensor_fov_deg=120.0)).range_m == 12.0


SCENARIO = """<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <uavType name="scout"><sensorRange>40</sensorRange><sensorFov>120</sensorFov><sensorNoise>0.5</sensorNoise>
      <sensorDetectProbability>{p}</sensorDetectProbability></uavType>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x><y>10</y><z>0</z></position><name>a</name><prefabName>scout</prefabName>
  </objectState>
</ArrayOfObjectState>
"""


def test_sensor_parameters_in_the_catalogue_round_trip() -> None:
    from utsim.scenario import dumps, loads

    scenario = loads(SCENARIO.format(p="0.8").encode(), "s.xml")
    kind = scenario.uavs[0].type
    assert (kind.sensor_range_m, kind.sensor_fov_deg, kind.sensor_noise_m, kind.sensor_p_detect) == (40, 120, 0.5, 0.8)
    assert loads(dumps(scenario), "again.xml") == scenario


def test_a_detection_probability_above_one_names_the_line() -> None:
    from utsim.errors import ScenarioError
    from utsim.scenario import loads

    with pytest.raises(ScenarioError, match=r"s\.xml:5"):
        loads(SCENARIO.format(p="1.5").encode(), "s.xml")


def test_detections_and_noise_do_not_depend_on_how_the_fleet_is_split() -> None:
    rng = np.random.default_rng(2)
    own = rng.uniform(0, 60, (10, 3))
    targets = rng.uniform(0, 60, (40, 3))
    target_ids = np.arange(101, 141)

    def looks(ids: np.ndarray) -> dict[tuple[int, int], tuple[float, ...]]:
        n = ids.size
        sensor = SensorModel(ids, np.full(n, 50.0), np.full(n, 360.0), np.full(n, 2.0), np.full(n, 0.5), 9)
        out = {}
        for _ in range(3):
            sensed = sensor.look(own[ids - 1], np.zeros((n, 3)), target_ids, targets, np.zeros_like(targets))
            for r, t, p in zip(sensed.row, sensed.target, sensed.position):
                out[(int(ids[r]), int(t), sensor.looks)] = tuple(np.round(p, 9))
        return out

    whole = looks(np.arange(1, 11))
    split = looks(np.arange(1, 6)) | looks(np.arange(6, 11))
    assert whole == split and 0.3 < len(whole) / (3 * 10 * 40) < 0.7  # about half detected, within range
