"""The MAVLink and PX4 numbers the autopilot names are pymavlink's."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from agents.core import nav, params


def test_parameter_types_are_mavlinks() -> None:
    assert (params.REAL32, params.INT32) == (mav.MAV_PARAM_TYPE_REAL32, mav.MAV_PARAM_TYPE_INT32) == (9, 6)


@pytest.mark.parametrize(("ours", "pymavlinks"), [
    ("PX4_MAIN_MANUAL", "PX4_CUSTOM_MAIN_MODE_MANUAL"),
    ("PX4_MAIN_ALTCTL", "PX4_CUSTOM_MAIN_MODE_ALTCTL"),
    ("PX4_MAIN_POSCTL", "PX4_CUSTOM_MAIN_MODE_POSCTL"),
    ("PX4_MAIN_AUTO", "PX4_CUSTOM_MAIN_MODE_AUTO"),
    ("PX4_MAIN_ACRO", "PX4_CUSTOM_MAIN_MODE_ACRO"),
    ("PX4_MAIN_OFFBOARD", "PX4_CUSTOM_MAIN_MODE_OFFBOARD"),
    ("PX4_MAIN_STABILIZED", "PX4_CUSTOM_MAIN_MODE_STABILIZED"),
    ("PX4_AUTO_READY", "PX4_CUSTOM_SUB_MODE_AUTO_READY"),
    ("PX4_AUTO_TAKEOFF", "PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF"),
    ("PX4_AUTO_LOITER", "PX4_CUSTOM_SUB_MODE_AUTO_LOITER"),
    ("PX4_AUTO_MISSION", "PX4_CUSTOM_SUB_MODE_AUTO_MISSION"),
    ("PX4_AUTO_RTL", "PX4_CUSTOM_SUB_MODE_AUTO_RTL"),
    ("PX4_AUTO_LAND", "PX4_CUSTOM_SUB_MODE_AUTO_LAND"),
])
def test_px4_custom_modes_are_pymavlinks(ours: str, pymavlinks: str) -> None:
    assert getattr(nav, ours) == getattr(mavutil, pymavlinks)


@pytest.mark.parametrize(("mode", "name"), [
    (nav.HOLD_MODE, "LOITER"), (nav.TAKEOFF_MODE, "TAKEOFF"), (nav.MISSION_MODE, "MISSION"), (nav.RTL_MODE, "RTL"),
    (nav.LAND_MODE, "LAND"), (nav.POSCTL_MODE, "POSCTL"), (nav.OFFBOARD_MODE, "OFFBOARD"),
])
def test_the_modes_reported_are_the_ones_pymavlink_sets(mode: int, name: str) -> None:
    _, main, sub = mavutil.px4_map[name]
    assert mode == nav.px4_mode(main, sub)
