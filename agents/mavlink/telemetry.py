"""The messages a vehicle streams, built from the autopilots' state for one row.

Default rates follow PX4 SITL's onboard link roughly; SET_MESSAGE_INTERVAL changes
them per vehicle. Times are sim time (time_boot_ms = sim ms since the run started).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.comms.remote_id import uas_id
from agents.core.nav import Mode
from utsim import geo

if TYPE_CHECKING:
    from agents.autopilot import Autopilots

DEFAULT_INTERVALS_S: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    mav.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 0.25,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mav.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 2.0,
    mav.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 0.2,
    mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_BASIC_ID: 1.0,
    mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION: 1.0,
    mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM: 1.0,
}
"""Streamed unasked (the OPEN_DRONE_ID_* only when the scenario has Remote ID, ORBIT_EXECUTION_STATUS only in an
orbit). ATTITUDE_QUATERNION is built too, streamed once a SET_MESSAGE_INTERVAL asks for it."""
EKF_GOOD = (mav.ESTIMATOR_ATTITUDE | mav.ESTIMATOR_VELOCITY_HORIZ | mav.ESTIMATOR_VELOCITY_VERT
            | mav.ESTIMATOR_POS_HORIZ_REL | mav.ESTIMATOR_POS_HORIZ_ABS | mav.ESTIMATOR_POS_VERT_ABS
            | mav.ESTIMATOR_PRED_POS_HORIZ_REL | mav.ESTIMATOR_PRED_POS_HORIZ_ABS)
"""The estimator is the simulation's truth: every solution it reports is good."""
SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
           | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_GPS
           | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | mav.MAV_SYS_STATUS_SENSOR_BATTERY | mav.MAV_SYS_STATUS_PREARM_CHECK)
HEALTHY = SENSORS | mav.MAV_SYS_STATUS_GEOFENCE
"""The health bits while the geofence holds. PX4 sets no geofence bit at all; MAVProxy reads a clear health bit as
a breach, so the bit is set unless the vehicle is in breach (agents.safety.geofence), when MAVProxy says so."""
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
"""What the vehicle does, and only that: the geofence, as PX4 (QGroundControl's GeoFence editor needs the bit); no
FTP (every request is NAKed) and no rally points (only empty ones are accepted), so ground stations do not offer
them, where PX4 sets those two as well."""
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as PX4 v1.15.0 release
GPS_SATELLITES = 12


class Telemetry:
    """Builds the streamed messages of one row of `pilots`."""

    def __init__(self, pilots: Autopilots, row: int) -> None:
        self.pilots = pilots
        self.row = row
        self._builders: dict[int, Callable[[], mav.MAVLink_message | None]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position,
            mav.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mav.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            mav.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position,
            mav.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
            mav.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: self.orbit_status,
            mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_BASIC_ID: self.drone_id_basic,
            mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION: self.drone_id_location,
            mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM: self.drone_id_system,
        }

    @property
    def _ms(self) -> int:
        return int(self.pilots.nav.now_ns // 1_000_000) & 0xFFFFFFFF

    def _geodetic(self, point: np.ndarray) -> tuple[int, int, float]:
        """Latitude and longitude in 1e-7 degrees, altitude in metres AMSL, of a world-frame point."""
        lat, lon, alt = geo.enu_to_geodetic(self.pilots.handler.origin, point)
        return int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), float(alt)

    def _here(self) -> tuple[int, int, float]:
        """`_geodetic` of the vehicle's observed position (every vehicle's worked out at once, once a tick)."""
        lat, lon, alt = self.pilots.nav.geodetic(self.pilots.handler.origin)[self.row].tolist()
        return int(round(lat * 1e7)), int(round(lon * 1e7)), alt

    def _yaw_cdeg(self) -> int:
        """The vehicle's heading, centidegrees clockwise from north (0..35999)."""
        return int(round(math.degrees(math.pi / 2 - float(self.pilots.nav.yaw[self.row])) % 360.0 * 100)) % 36000

    def _heading_cdeg(self) -> int:
        """The course over the ground, centidegrees clockwise from north (0 when hovering)."""
        v = self.pilots.nav.velocity[self.row]
        if math.hypot(v[0], v[1]) < 0.2:
            return 0
        return int(round(math.degrees(math.atan2(v[0], v[1])) % 360.0 * 100)) % 36000

    def builds(self, msg_id: int) -> bool:
        """Whether this vehicle sends message `msg_id` (when it applies: ORBIT_EXECUTION_STATUS in an orbit)."""
        return msg_id in self._builders

    def build(self, msg_id: int) -> mav.MAVLink_message | None:
        """Message `msg_id` now; None if the vehicle does not send it, or not now."""
        builder = self._builders.get(msg_id)
        return builder() if builder else None

    def heartbeat(self) -> mav.MAVLink_message:
        nav, row = self.pilots.nav, self.row
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_AUTO_ENABLED
        if nav.armed[row]:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if nav.collided[row]:
            status = mav.MAV_STATE_FLIGHT_TERMINATION
        elif nav.failsafe[row] or self.pilots.geofence.acting[row]:
            status = mav.MAV_STATE_CRITICAL
        elif not nav.powered[row]:
            status = mav.MAV_STATE_POWEROFF
        else:
            status = mav.MAV_STATE_ACTIVE if nav.armed[row] else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base,
                                             int(nav.flight_mode[row]), status, 3)

    def global_position(self) -> mav.MAVLink_message:
        nav, row = self.pilots.nav, self.row
        lat, lon, alt = self._here()
        ned = geo.enu_to_ned(nav.velocity[row])
        rel = nav.position[row, 2] - nav.home[row, 2]
        return mav.MAVLink_global_position_int_message(
            self._ms, lat, lon, int(round(alt * 1000)), int(round(rel * 1000)),
            *(int(np.clip(round(c * 100), -32767, 32767)) for c in ned), self._yaw_cdeg())

    def _euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) radians, NED: yaw clockwise from north; roll and pitch tilt the body z axis onto
        the mean thrust of the last period."""
        heading = math.pi / 2 - float(self.pilots.nav.yaw[self.row])
        yaw = math.remainder(heading, 2 * math.pi)
        east, north, up = (float(c) for c in self.pilots.nav.thrust[self.row])
        roll = pitch = 0.0
        if up > 1e-6:
            forward = north * math.cos(heading) + east * math.sin(heading)
            right = -north * math.sin(heading) + east * math.cos(heading)
            pitch, roll = -math.atan2(forward, up), math.atan2(right, up)
        return roll, pitch, yaw

    def attitude(self) -> mav.MAVLink_message:
        return mav.MAVLink_attitude_message(self._ms, *self._euler(), 0.0, 0.0, 0.0)

    def attitude_quaternion(self) -> mav.MAVLink_message:
        """The same attitude as a quaternion (w, x, y, z), ZYX Euler order as PX4's."""
        roll, pitch, yaw = self._euler()
        cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
             cr * cp * sy - sr * sp * cy)
        return mav.MAVLink_attitude_quaternion_message(self._ms, *q, 0.0, 0.0, 0.0)

    def vfr_hud(self) -> mav.MAVLink_message:
        """What QGroundControl's instrument panel shows: speeds, heading (degrees), throttle, altitude, climb."""
        nav, row = self.pilots.nav, self.row
        v = nav.velocity[row]
        ground = math.hypot(float(v[0]), float(v[1]))
        _, _, alt = self._here()
        # throttle: thrust over the most the type has, as a share (hovering takes 1 / maxThrustPerWeight of it)
        most = float(nav.fleet.max_thrust_n[row])
        thrust = float(np.linalg.norm(nav.thrust[row]))
        throttle = int(np.clip(round(100 * thrust / most), 0, 100)) if most > 0 and nav.armed[row] else 0
        return mav.MAVLink_vfr_hud_message(ground, ground, self._yaw_cdeg() // 100, throttle, alt, float(v[2]))

    def local_position(self) -> mav.MAVLink_message:
        """NED about the world origin, the frame SET_POSITION_TARGET_LOCAL_NED takes."""
        nav, row = self.pilots.nav, self.row
        x, y, z = (float(c) for c in geo.enu_to_ned(nav.position[row]))
        vx, vy, vz = (float(c) for c in geo.enu_to_ned(nav.velocity[row]))
        return mav.MAVLink_local_position_ned_message(self._ms, x, y, z, vx, vy, vz)

    def altitude(self) -> mav.MAVLink_message:
        nav, row = self.pilots.nav, self.row
        _, _, amsl = self._here()
        z = float(nav.position[row, 2])
        relative = z - float(nav.home[row, 2])
        return mav.MAVLink_altitude_message(int(nav.now_ns // 1000), amsl, amsl, z, relative, float("nan"), z)

    def estimator_status(self) -> mav.MAVLink_message:
        return mav.MAVLink_estimator_status_message(int(self.pilots.nav.now_ns // 1000), EKF_GOOD, 0.05, 0.05, 0.05,
                                                    0.05, 0.0, 0.0, 0.5, 0.8)

    def orbit_status(self) -> mav.MAVLink_message | None:
        """Where QGroundControl draws the circle being flown: only in an orbit, as PX4 sends it."""
        nav, row = self.pilots.nav, self.row
        if nav.mode[row] != Mode.ORBIT:
            return None
        lat, lon, alt = self._geodetic(nav.orbit_center[row])
        return mav.MAVLink_orbit_execution_status_message(int(nav.now_ns // 1000), float(nav.orbit_radius_m[row]),
                                                          mav.MAV_FRAME_GLOBAL,
                                                          lat, lon, alt)

    def gps_raw(self) -> mav.MAVLink_message:
        nav, row = self.pilots.nav, self.row
        lat, lon, alt = self._here()
        speed = math.hypot(nav.velocity[row, 0], nav.velocity[row, 1])
        return mav.MAVLink_gps_raw_int_message(
            int(nav.now_ns // 1000), mav.GPS_FIX_TYPE_3D_FIX, lat, lon, int(round(alt * 1000)), 80, 120,
            int(round(speed * 100)), self._heading_cdeg(), GPS_SATELLITES, int(round(alt * 1000)), 500, 800, 100, 0,
            0)

    def _voltage_v(self) -> float:
        p, row = self.pilots.params, self.row
        cells = p.get(row, "BAT1_N_CELLS")
        empty, full = p.get(row, "BAT1_V_EMPTY"), p.get(row, "BAT1_V_CHARGED")
        return cells * (empty + float(self.pilots.battery.charge[row]) * (full - empty))

    def _remaining(self) -> int:
        return int(round(float(self.pilots.battery.charge[self.row]) * 100))

    def sys_status(self) -> mav.MAVLink_message:
        health = HEALTHY & ~mav.MAV_SYS_STATUS_GEOFENCE if self.pilots.geofence.breach[self.row].any() else HEALTHY
        return mav.MAVLink_sys_status_message(SENSORS, SENSORS, health, 100, int(self._voltage_v() * 1000), -1,
                                              self._remaining(), 0, 0, 0, 0, 0, 0)

    def extended_sys_state(self) -> mav.MAVLink_message:
        nav, row = self.pilots.nav, self.row
        if not nav.airborne[row]:
            landed = mav.MAV_LANDED_STATE_ON_GROUND
        elif nav.mode[row] == Mode.LAND:
            landed = mav.MAV_LANDED_STATE_LANDING
        elif nav.mode[row] == Mode.TAKEOFF:
            landed = mav.MAV_LANDED_STATE_TAKEOFF
        else:
            landed = mav.MAV_LANDED_STATE_IN_AIR
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed)

    def home_position(self) -> mav.MAVLink_message:
        home = self.pilots.nav.home[self.row]
        lat, lon, alt = self._geodetic(home)
        n, e, d = (float(c) for c in geo.enu_to_ned(home))
        return mav.MAVLink_home_position_message(lat, lon, int(round(alt * 1000)), n, e, d, [1.0, 0.0, 0.0, 0.0],
                                                 0.0, 0.0, 0.0, int(self.pilots.nav.now_ns // 1000))

    def battery_status(self) -> mav.MAVLink_message:
        p, row = self.pilots.params, self.row
        cells = int(p.get(row, "BAT1_N_CELLS"))
        cell_mv = int(self._voltage_v() / cells * 1000)
        voltages = [cell_mv if i < cells else 65535 for i in range(10)]
        charge = float(self.pilots.battery.charge[row])
        state = (mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY if charge <= p.get(row, "BAT_EMERGEN_THR") else
                 mav.MAV_BATTERY_CHARGE_STATE_CRITICAL if charge <= p.get(row, "BAT_CRIT_THR") else
                 mav.MAV_BATTERY_CHARGE_STATE_LOW if charge <= p.get(row, "BAT_LOW_THR") else
                 mav.MAV_BATTERY_CHARGE_STATE_OK)
        return mav.MAVLink_battery_status_message(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767,
                                                  voltages, -1, -1, -1, self._remaining(), 0, state, [0, 0, 0, 0],
                                                  0, 0)

    def mission_current(self) -> mav.MAVLink_message:
        missions, row = self.pilots.missions, self.row
        total = len(missions.items[row])
        seq = min(missions.current[row], max(total - 1, 0))
        state = (mav.MISSION_STATE_NO_MISSION if total == 0 else
                 mav.MISSION_STATE_COMPLETE if missions.current[row] >= total else
                 mav.MISSION_STATE_ACTIVE if missions.flying(row) else mav.MISSION_STATE_PAUSED)
        return mav.MAVLink_mission_current_message(seq, total, state, 0)

    # -- Remote ID (agents.comms.remote_id), as the Open Drone ID messages say it --------------------

    def drone_id_basic(self) -> mav.MAVLink_message | None:
        if self.pilots.remote_id is None:
            return None
        uas = uas_id(int(self.pilots.fleet.ids[self.row])).encode()[:20].ljust(20, b"\0")
        return mav.MAVLink_open_drone_id_basic_id_message(0, 0, [0] * 20, mav.MAV_ODID_ID_TYPE_SERIAL_NUMBER,
                                                          mav.MAV_ODID_UA_TYPE_HELICOPTER_OR_MULTIROTOR, list(uas))

    def drone_id_location(self) -> mav.MAVLink_message | None:
        """Where the vehicle is, as its Remote ID says: course, speeds (cm/s), position, height over take-off,
        time (seconds after the hour of sim time)."""
        if self.pilots.remote_id is None:
            return None
        nav, row = self.pilots.nav, self.row
        lat, lon, alt = self._here()
        v = nav.velocity[row]
        horizontal = math.hypot(v[0], v[1])
        status = mav.MAV_ODID_STATUS_AIRBORNE if nav.airborne[row] else mav.MAV_ODID_STATUS_GROUND
        course = self._heading_cdeg() // 100 if horizontal >= 0.2 else 361  # degrees (361: unknown)
        height = float(nav.position[row, 2] - nav.home[row, 2])
        return mav.MAVLink_open_drone_id_location_message(
            0, 0, [0] * 20, status, course, min(int(round(horizontal * 100)), 25425),
            max(-6200, min(int(round(float(v[2]) * 100)), 6200)), lat, lon, alt, alt,
            mav.MAV_ODID_HEIGHT_REF_OVER_TAKEOFF, height, mav.MAV_ODID_HOR_ACC_1_METER, mav.MAV_ODID_VER_ACC_1_METER,
            mav.MAV_ODID_VER_ACC_1_METER, mav.MAV_ODID_SPEED_ACC_0_3_METERS_PER_SECOND,
            round((nav.now_ns / 1e9) % 3600.0, 1), mav.MAV_ODID_TIME_ACC_0_1_SECOND)

    def drone_id_system(self) -> mav.MAVLink_message | None:
        """The operator's place (where the vehicle took off) and the time (whole seconds of sim time)."""
        if self.pilots.remote_id is None:
            return None
        lat, lon, alt = self._geodetic(self.pilots.nav.home[self.row])
        return mav.MAVLink_open_drone_id_system_message(
            0, 0, [0] * 20, mav.MAV_ODID_OPERATOR_LOCATION_TYPE_TAKEOFF, mav.MAV_ODID_CLASSIFICATION_TYPE_UNDECLARED,
            lat, lon, 1, 0, -1000.0, -1000.0, mav.MAV_ODID_CATEGORY_EU_UNDECLARED, mav.MAV_ODID_CLASS_EU_UNDECLARED,
            alt, int(self.pilots.nav.now_ns // 1_000_000_000))

    def autopilot_version(self) -> mav.MAVLink_message:
        sysid = int(self.pilots.fleet.ids[self.row])
        return mav.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                     [0] * 8, 0, 0, 0x55540000 + sysid, [0] * 18)
