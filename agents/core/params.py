"""The autopilot parameters (a small, real PX4 set), one column per parameter, one row per UAV.

Values are float64 in a (N, P) table; INT32 parameters hold whole numbers. The ones
that change behaviour are read where they act (MIS_TAKEOFF_ALT by takeoff,
MPC_XY_CRUISE by the cruise speed, RTL_RETURN_ALT by RTL, BAT_* by the battery
failsafe and the reported voltage, COM_OF_LOSS_T and COM_OBL_RC_ACT by the offboard
loss failsafe and the switch to OFFBOARD, NAV_DLL_ACT and COM_DL_LOSS_T by the data-link
loss failsafe, COM_DISARM_LAND and COM_DISARM_PRFLT by the automatic disarming on the ground, GF_* and
COM_FAIL_ACT_T by the geofence). A few more are kept only so the setup scripts that set them (RC, speed
limits) run as they do on PX4.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

REAL32: int = mav.MAV_PARAM_TYPE_REAL32
INT32: int = mav.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    kind: int = REAL32
    minimum: float = -np.inf
    maximum: float = np.inf


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, REAL32, 0.0, 1000.0),
    ParamSpec("MPC_XY_CRUISE", 5.0, REAL32, 0.0, 100.0),
    ParamSpec("RTL_RETURN_ALT", 60.0, REAL32, 0.0, 1000.0),
    ParamSpec("CAL_ACC0_ID", 1310988, INT32),
    ParamSpec("CAL_GYRO0_ID", 1310988, INT32),
    ParamSpec("CAL_MAG0_ID", 197388, INT32),
    ParamSpec("SYS_HITL", 0, INT32, 0, 2),
    ParamSpec("MAV_SYS_ID", 1, INT32, 1, 250),
    ParamSpec("BAT1_N_CELLS", 4, INT32, 1, 16),
    ParamSpec("BAT1_V_CHARGED", 4.05, REAL32, 3.0, 5.0),
    ParamSpec("BAT1_V_EMPTY", 3.5, REAL32, 2.5, 4.5),
    ParamSpec("BAT_LOW_THR", 0.15, REAL32, 0.0, 0.5),
    ParamSpec("BAT_CRIT_THR", 0.07, REAL32, 0.0, 0.5),
    ParamSpec("BAT_EMERGEN_THR", 0.05, REAL32, 0.0, 0.5),
    ParamSpec("COM_LOW_BAT_ACT", 3, INT32, 0, 3),
    # 0 warning only, 1 return at critical, 2 land at critical, 3 return at critical and land at emergency.
    ParamSpec("COM_OF_LOSS_T", 1.0, REAL32, 0.0, 60.0),
    # Seconds without an offboard setpoint after which OFFBOARD is lost (and may not be entered in flight).
    ParamSpec("COM_OBL_RC_ACT", 0, INT32, 0, 7),
    # The mode OFFBOARD is left for (agents.safety.offboard): 0 position, 1 altitude, 2 manual (all three hold
    # here, without RC), 3 return, 4 land, 5 hold, 6 terminate, 7 disarm.
    ParamSpec("NAV_DLL_ACT", 0, INT32, 0, 6),
    # The data-link loss failsafe (agents.comms.datalink): 0 disabled, 1 hold, 2 return, 3 land, 5 terminate, 6 disarm.
    ParamSpec("COM_DL_LOSS_T", 10, INT32, 5, 300),
    # Seconds without a ground station's heartbeat after which the data link is lost.
    ParamSpec("NAV_RCL_ACT", 2, INT32, 0, 6),
    ParamSpec("COM_RCL_EXCEPT", 0, INT32, 0, 31),
    ParamSpec("COM_RC_IN_MODE", 3, INT32, 0, 4),
    # RC: stored for the setup scripts that set them; UTSim has no RC, so no RC loss either.
    ParamSpec("MPC_XY_VEL_MAX", 12.0, REAL32, 0.0, 20.0),
    # m/s: stored and reported; the vehicle's own limit is its type's maxSpeed.
    ParamSpec("COM_DISARM_LAND", 2.0, REAL32, -1.0, 20.0),
    # Seconds on the ground after landing before a vehicle a ground station flies disarms (<= 0: it does not).
    ParamSpec("COM_DISARM_PRFLT", 10.0, REAL32, -1.0, 20.0),
    # Seconds armed on the ground without taking off before it disarms again (<= 0: it does not).
    ParamSpec("MPC_ACC_HOR", 3.0, REAL32, 2.0, 15.0),
    # m/s^2, horizontal acceleration in auto modes: a pause (DO_REPOSITION with no position) stops at the
    # point this braking reaches, as PX4's navigator does.
    ParamSpec("MPC_ACC_HOR_MAX", 5.0, REAL32, 2.0, 15.0),
    ParamSpec("MPC_JERK_AUTO", 4.0, REAL32, 1.0, 80.0),
    ParamSpec("MPC_ACC_UP_MAX", 4.0, REAL32, 2.0, 15.0),
    ParamSpec("MPC_ACC_DOWN_MAX", 3.0, REAL32, 2.0, 15.0),
    # m/s^2 and m/s^3: the jerk-limited stop the geofence's prediction (GF_PREDICT) assumes, as PX4's
    # GeofenceBreachAvoidance computes it.
    ParamSpec("GF_ACTION", 2, INT32, 0, 5),
    # The geofence's breach action (agents.safety.geofence): 0 none, 1 warning, 2 hold, 3 return, 4 terminate,
    # 5 land.
    ParamSpec("GF_MAX_HOR_DIST", 0.0, REAL32, 0.0, 10000.0),
    ParamSpec("GF_MAX_VER_DIST", 0.0, REAL32, 0.0, 10000.0),
    # Metres from home, horizontally and above it, beyond which the fence is breached (0: no limit).
    ParamSpec("GF_PREDICT", 0, INT32, 0, 1),
    # 1: test the point the UAV would stop at (braking from its speed), not where it is.
    ParamSpec("GF_SOURCE", 0, INT32, 0, 1),
    # Stored: UTSim's position is the estimate and the GPS alike.
    ParamSpec("COM_FAIL_ACT_T", 5.0, REAL32, 0.0, 25.0),
    # Seconds a failsafe's Return or Land waits in Hold first (Hold and Terminate do not wait).
    ParamSpec("MC_ORBIT_RAD_MAX", 1000.0, REAL32, 1.0, 10000.0),
    ParamSpec("MC_ORBIT_YAW_MOD", 0, INT32, 0, 4),
    # DO_ORBIT: the largest radius, and the yaw behaviour of an orbit that gives none (ORBIT_YAW_BEHAVIOUR).
)
INDEX = {spec.name: i for i, spec in enumerate(SPECS)}


class Params:
    """(N, P) parameter values of N UAVs."""

    def __init__(self, n: int, sysids: np.ndarray, cruise_mps: float) -> None:
        self.values = np.tile(np.array([s.default for s in SPECS], dtype=float), (n, 1))
        self.values[:, INDEX["MAV_SYS_ID"]] = sysids
        self.values[:, INDEX["MPC_XY_CRUISE"]] = cruise_mps

    def column(self, name: str) -> np.ndarray:
        """(N,) the values of parameter `name`."""
        return self.values[:, INDEX[name]]

    def get(self, row: int, name: str) -> float:
        return float(self.values[row, INDEX[name]])

    def set(self, row: int, name: str, value: float) -> float | None:
        """Set one value (clamped to its range, whole for INT32); None if `name` is unknown."""
        index = INDEX.get(name)
        if index is None or not np.isfinite(value):
            return None
        spec = SPECS[index]
        value = float(np.clip(value, spec.minimum, spec.maximum))
        if spec.kind == INT32:
            value = float(round(value))
        self.values[row, index] = value
        return value


def encode_value(value: float, kind: int) -> float:
    """The float of PARAM_VALUE / PARAM_SET: INT32 bytewise (PX4's PARAM_ENCODE_BYTEWISE)."""
    if kind == INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_value(wire: float, kind: int) -> float:
    if kind == INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)
