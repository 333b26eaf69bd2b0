"""A MAVSDK (mavsdk-python 4.x, libcmavsdk) ground station, run as its own process by test_mavlink_mavsdk.py.

    python tests/mavsdk_gcs.py PORT TARGET_LAT TARGET_LON TARGET_ALT_AMSL WP_LAT WP_LON

Listens on udpin://127.0.0.1:PORT; sets and reads the parameters PX4 setup scripts set (the
param plugin), arms, takes off, goes to the target, orbits it, uploads, downloads and flies a
two-waypoint mission (the second waypoint at the target), holds, returns to launch and lands. Prints one JSON line per step: {"step": ..., "ok": ..., ...}.
"""

from __future__ import annotations

import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action, OrbitYawBehavior
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.param import Param, ParamError
from mavsdk.plugins.telemetry import Telemetry


def report(step: str, **values: object) -> None:
    print(json.dumps({"step": step, **values}), flush=True)


def wait(predicate, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def distance_m(position: object, lat: float, lon: float) -> float:
    """Horizontal metres from a telemetry position to (lat, lon) (flat-earth, fine at a few metres)."""
    north = (position.latitude_deg - lat) * 111_320.0  # type: ignore[attr-defined]
    east = (position.longitude_deg - lon) * 111_320.0 * math.cos(math.radians(lat))  # type: ignore[attr-defined]
    return math.hypot(north, east)


def main() -> int:
    port, lat, lon, alt = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    wp_lat, wp_lon = float(sys.argv[5]), float(sys.argv[6])
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = sdk.first_autopilot(20.0)
    report("connected", ok=system is not None)
    if system is None:
        return 1
    telemetry, action, mission = Telemetry(system), Action(system), Mission(system)
    report("health", ok=wait(lambda: telemetry.health_all_ok(), 20))
    report("flight_mode", mode=telemetry.flight_mode().name)
    param = Param(system)
    started = time.monotonic()
    param.set_param_int("NAV_DLL_ACT", 0)
    param.set_param_int("COM_RCL_EXCEPT", 4)
    param.set_param_float("MPC_XY_VEL_MAX", 10.0)
    report("params_set", ok=param.get_param_int("COM_RCL_EXCEPT") == 4
           and abs(param.get_param_float("MPC_XY_VEL_MAX") - 10.0) < 1e-6, seconds=time.monotonic() - started)
    started = time.monotonic()
    try:
        param.set_param_float("NO_SUCH_PARAM", 1.0)
        refused = "accepted"
    except ParamError as exc:
        refused = exc.result.name
    report("param_unknown", result=refused, seconds=time.monotonic() - started)
    action.set_takeoff_altitude(8.0)
    action.arm()
    report("arm", ok=wait(lambda: telemetry.armed(), 5))
    action.takeoff()
    report("takeoff", ok=wait(lambda: abs(telemetry.position().relative_altitude_m - 8.0) < 0.5, 30))
    action.goto_location(lat, lon, alt, 0.0)
    report("goto", ok=wait(lambda: abs(telemetry.position().latitude_deg - lat) < 3e-6
                           and abs(telemetry.position().longitude_deg - lon) < 3e-6, 30))
    action.do_orbit(6.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, alt)
    time.sleep(3.0)  # the vehicle flies out to the circle
    report("orbit", ok=wait(lambda: telemetry.flight_mode().name == "POSCTL", 5),
           away_m=distance_m(telemetry.position(), lat, lon))
    action.goto_location(lat, lon, alt, 0.0)
    plan = MissionPlan([MissionItem(latitude_deg=wp_lat, longitude_deg=wp_lon, relative_altitude_m=10.0,
                                    speed_m_s=6.0, is_fly_through=False, loiter_time_s=0.0),
                        MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=10.0, speed_m_s=6.0,
                                    is_fly_through=False, loiter_time_s=0.0)])
    mission.upload_mission(plan)
    report("mission_upload", ok=True)
    report("mission_download", ok=len(mission.download_mission().mission_items) == 2)
    mission.start_mission()
    report("mission", ok=wait(lambda: mission.is_mission_finished(), 40), mode=telemetry.flight_mode().name)
    action.hold()
    report("hold", ok=wait(lambda: telemetry.flight_mode().name == "HOLD", 5))
    action.return_to_launch()
    report("rtl", ok=wait(lambda: not telemetry.in_air(), 60))
    report("done", ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
