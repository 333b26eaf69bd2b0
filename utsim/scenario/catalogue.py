"""The UAV-type catalogue: the built-in `basicDrone`, a catalogue file, inline types.

A catalogue file (``<uavTypes>`` of ``<uavType name="..." base="...">`` entries,
schema ``utsim/data/uav_types.xsd``) is named by the scenario's
``<environment><uavTypes>FILE</uavTypes>`` (relative to the scenario) or found
beside it as ``uav_types.xml``. A scenario's environment may also define types
inline. Each type starts from its base (default ``basicDrone``) and sets what it lists;
a UAV's ``uavData`` overrides its type's values with the same names.
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from utsim.errors import ScenarioError
from utsim.scenario.model import UavType
from utsim.scenario.xmlread import Reader, children, local, parse_xml

BUILTIN = UavType()

# Element / uavData key (lower case) -> UavType field. The first key of a field is how the writer spells it.
KEYS: dict[str, str] = {
    "mass": "mass_kg",
    "sensingrange": "sensing_range_m",
    "txrange": "tx_range_m",
    "transmitrange": "tx_range_m",
    "maxspeed": "max_speed_mps",
    "maxelevation": "max_elevation_m",
    "maxthrustperweight": "max_thrust_per_weight",
    "maxyawrate": "max_yaw_rate_dps",
    "drag": "drag_n_per_mps",
    "battery": "battery_wh",
    "batterycapacity": "battery_wh",
    "hoverpower": "hover_power_w",
    "fuel": "fuel_kg",
    "fuelburn": "fuel_burn_kg_per_s",
    "priority": "priority",
    "radius": "radius_m",
    "height": "height_m",
    "processingradius": "processing_radius_m",
    "processingradiusperspeed": "processing_radius_per_mps",
    "sensorrange": "sensor_range_m",
    "sensorfov": "sensor_fov_deg",
    "sensornoise": "sensor_noise_m",
    "sensordetectprobability": "sensor_p_detect",
}
SPELLING = {"mass_kg": "mass", "sensing_range_m": "sensingRange", "tx_range_m": "txRange",
            "max_speed_mps": "maxSpeed", "max_elevation_m": "maxElevation",
            "max_thrust_per_weight": "maxThrustPerWeight", "max_yaw_rate_dps": "maxYawRate", "drag_n_per_mps": "drag", "battery_wh": "battery",
            "hover_power_w": "hoverPower", "fuel_kg": "fuel", "fuel_burn_kg_per_s": "fuelBurn",
            "priority": "priority", "radius_m": "radius", "height_m": "height",
            "processing_radius_m": "processingRadius", "processing_radius_per_mps": "processingRadiusPerSpeed",
            "sensor_range_m": "sensorRange", "sensor_fov_deg": "sensorFov", "sensor_noise_m": "sensorNoise",
            "sensor_p_detect": "sensorDetectProbability"}
LIMITS = {"sensor_fov_deg": 360.0, "sensor_p_detect": 1.0}
"""Upper bounds of fields that have one."""
AIRCRAFT_TYPES = ("multirotor", "fixedWing", "vtol")


def numeric(kind: type, value: float, reader: Reader, el: etree._Element, key: str, field_name: str = "") -> float:
    if value < 0:
        raise reader.error(el, f"{key} must not be negative")
    if field_name in LIMITS and value > LIMITS[field_name]:
        raise reader.error(el, f"{key} must be at most {LIMITS[field_name]:g}, got {value:g}")
    if kind is int:
        if value != int(value):
            raise reader.error(el, f"{key} must be a whole number, got {value:g}")
        return int(value)
    return value


def parse_type(reader: Reader, el: etree._Element, known: dict[str, UavType]) -> UavType:
    """One <uavType name=... base=...> element (already schema-checked)."""
    name = el.get("name", "").strip()
    base_name = el.get("base", BUILTIN.name).strip()
    base = known.get(base_name)
    if base is None:
        raise reader.error(el, f"uavType {name!r}: unknown base type {base_name!r} (known: {', '.join(known)})")
    values: dict[str, object] = {"name": name}
    kinds = UavType.field_names()
    for item in children(el):
        key = local(item)
        if key == "aircraftType":
            values["aircraft_type"] = (item.text or "").strip()
        elif key == "dimensions":
            x, y, z = reader.vector(item, "<dimensions>")
            values["radius_m"] = max(abs(x), abs(z)) / 2
            values["height_m"] = abs(y)
        else:
            field_name = KEYS[key.lower()]
            values[field_name] = numeric(kinds[field_name], reader.number(item, f"<{key}>"), reader, item, key,
                                         field_name)
    result = base.overridden(values)
    if result.mass_kg <= 0:
        raise reader.error(el, f"uavType {name!r}: mass must be positive")
    return result


def parse_types(reader: Reader, elements: list[etree._Element], known: dict[str, UavType]) -> dict[str, UavType]:
    """Types in file order (a type may use an earlier one as base); returns `known` extended."""
    out = dict(known)
    for el in elements:
        name = el.get("name", "").strip()
        out[name] = parse_type(reader, el, out)
    return out


def load_file(path: Path, known: dict[str, UavType]) -> dict[str, UavType]:
    """A catalogue file; raises ScenarioError naming the catalogue's file and line."""
    name = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(name, None, "UAV-type catalogue: no such file") from None
    except OSError as exc:
        raise ScenarioError(name, None, f"cannot read: {exc.strerror}") from None
    root = parse_xml(data, name, "uav_types.xsd")
    return parse_types(Reader(name), children(root, "uavType"), known)


def overrides(reader: Reader, data: etree._Element | None, base: UavType) -> UavType:
    """A UAV's uavData key/value overrides of its type."""
    if data is None:
        return base
    kinds = UavType.field_names()
    values: dict[str, object] = {}
    for pair in children(data, "KeyValuePairOfStringString"):
        key = reader.text(pair, "Key")
        value_el = reader.child(pair, "Value")
        assert value_el is not None
        if key.lower() == "aircrafttype":
            kind = (value_el.text or "").strip()
            if kind not in AIRCRAFT_TYPES:
                raise reader.error(value_el, f"uavData aircraftType must be one of {', '.join(AIRCRAFT_TYPES)}")
            values["aircraft_type"] = kind
            continue
        field_name = KEYS.get(key.lower())
        if field_name is None:
            known = ", ".join(sorted(set(SPELLING.values()) | {"aircraftType"}))
            raise reader.error(pair, f"unknown uavData key {key!r} (known: {known})")
        value = numeric(kinds[field_name], reader.number(value_el, f"uavData {key}"), reader, value_el, f"uavData {key}",
                        field_name)
        values[field_name] = value
    if values.get("mass_kg", 1.0) == 0:
        raise reader.error(data, "uavData mass must be positive")
    return base.overridden(values)
