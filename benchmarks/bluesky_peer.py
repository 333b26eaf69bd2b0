"""The BlueSky open air-traffic simulator at a given fleet size, as a peer for `utsim bench`.

    .venv/bin/python benchmarks/bluesky_peer.py --uavs N [--duration SIM_S] [--asas {on,off,both}]
        [--asas-dt S] [--venv PATH] [--timeout S] [--json]

BlueSky is not a dependency of the project: this script installs `bluesky-simulator` into
a venv of its own (benchmarks/.bluesky-venv by default, made with the python that runs the
script and reused while it works) and runs a small driver there with that venv's python.

The driver starts BlueSky in detached sim mode (`bluesky.init(mode="sim", detached=True)`:
no GUI, no network node, no server) with its working folder inside the venv, and builds the
same fleet as UTSim's benchmark: N `M600` (DJI Matrice 600, a hexacopter of the OpenAP
performance model's rotorcraft) at random positions in a square of side sqrt(N / 1500) km
(1,500 UAVs per km2, at least 100 m) around 52 N 4 E, all at 50 m, 5 m/s, each flying
toward a random target in the square (created in one vectorised `traf.cre`, heading toward
the target, then `ADDWPT` to it so that BlueSky's LNAV steers there). The step is 0.05 s
(`DT 0.05`); BlueSky's own defaults stay for the rest (performance and FMS updates each 1 s).

Conflict detection is either off, or on with the compiled state-based method (CSTATEBASED,
else STATEBASED), a 50 m protected-zone radius (ZONER), a 50 ft half height (ZONEDH; all
fly at one altitude, so every pair is vertically in conflict), a 20 s look-ahead (DTLOOK;
BlueSky's 300 s default is for airliners), BlueSky's 1 s detection interval (--asas-dt
changes it), and no resolution (UTSim's scenario has no avoidance either).

What is timed is the fast-time path alone: `bs.sim.step()` in a loop for the requested sim
time, after start-up and after one first step that takes in the commands. The driver checks
that the sim clock advanced by that much, that N aircraft exist and that they flew. The
result is one JSON object per case; --json ends the output with one object of all cases.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_VENV = HERE / ".bluesky-venv"
REQUIREMENT = "bluesky-simulator==1.1.1"
PER_KM2 = 1500.0
MIN_SIDE_M = 100.0

log = logging.getLogger("benchmarks.bluesky_peer")
_ready: set[Path] = set()  # venvs already found to work in this process


class BlueskyError(Exception):
    """BlueSky could not be installed or run, or its run did not do what was asked."""


DRIVER = r'''
import json, math, sys, time
args = json.loads(sys.argv[1])
out, sys.stdout = sys.stdout, sys.stderr  # BlueSky's start-up chatter goes to stderr


def fail(message):
    print("error: " + message, file=sys.stderr)
    raise SystemExit(3)


from importlib.metadata import version
import numpy as np
import bluesky as bs
from bluesky.traffic.asas import ConflictDetection

bs.init(mode="sim", detached=True, workdir=args["workdir"])
n, dt = args["uavs"], args["dt_s"]
rng = np.random.default_rng(args["seed"])
half = args["side_m"] / 2
start, target = rng.uniform(-half, half, (n, 2)), rng.uniform(-half, half, (n, 2))
lat0, lon0 = args["lat"], args["lon"]
m_lat, m_lon = 111320.0, 111320.0 * math.cos(math.radians(lat0))
lat, lon = lat0 + start[:, 1] / m_lat, lon0 + start[:, 0] / m_lon
tlat, tlon = lat0 + target[:, 1] / m_lat, lon0 + target[:, 0] / m_lon
hdg = np.degrees(np.arctan2(target[:, 0] - start[:, 0], target[:, 1] - start[:, 1])) % 360.0
ids = [f"U{i}" for i in range(n)]

bs.stack.stack("CASMACHTHR 0")  # speeds are never Mach numbers
bs.stack.stack(f"DT {dt}")
bs.traf.cre(ids, args["aircraft_type"], lat, lon, hdg, args["altitude_m"], args["speed_mps"])
for i in range(n):
    bs.stack.stack(f"ADDWPT {ids[i]} {tlat[i]:.7f} {tlon[i]:.7f}")
method = "OFF"
if args["asas"]:
    methods = ConflictDetection.derived()
    method = "CSTATEBASED" if "CSTATEBASED" in methods else "STATEBASED"
    bs.stack.stack(f"CDMETHOD {method}")
    bs.stack.stack(f"ZONER {args['pz_radius_m'] / 1852.0}")
    bs.stack.stack(f"ZONEDH {args['pz_half_height_ft']}")
    bs.stack.stack(f"DTLOOK {args['lookahead_s']}")
    bs.traf.asastimer.setdt(args["asas_dt_s"])
bs.sim.step()  # takes in the commands above; not timed

selected = ConflictDetection.selected().__name__.upper()
if args["asas"] and selected != method:
    fail(f"conflict detection is {selected}, not {method}")
if bs.traf.ntraf != n:
    fail(f"{bs.traf.ntraf} aircraft exist, not {n}")
if abs(bs.sim.simdt - dt) > 1e-9:
    fail(f"the step is {bs.sim.simdt} s, not {dt} s")
steps = max(1, round(args["duration_s"] / dt))
t0, d0 = bs.sim.simt, bs.traf.distflown.copy()
peak_conflicts = 0
wall0 = time.perf_counter()
for _ in range(steps):
    bs.sim.step()
    peak_conflicts = max(peak_conflicts, len(bs.traf.cd.confpairs_unique))
wall_s = time.perf_counter() - wall0
sim_s = bs.sim.simt - t0
if abs(sim_s - steps * dt) > 1e-6:
    fail(f"sim time advanced {sim_s:.3f} s, not {steps * dt:.3f} s")
flown = float(np.mean(bs.traf.distflown - d0))
if flown < 0.5 * args["speed_mps"] * sim_s:
    fail(f"the aircraft flew {flown:.1f} m on average in {sim_s:g} s")
print(json.dumps({
    "uavs": n, "asas": args["asas"], "sim_s": round(sim_s, 6), "wall_s": wall_s,
    "realtime_factor": sim_s / wall_s, "aircraft_type": args["aircraft_type"],
    "bluesky_version": version("bluesky-simulator"),
    "performance_model": bs.settings.performance_model, "dt_s": dt, "steps": steps,
    "side_m": args["side_m"], "altitude_m": args["altitude_m"], "speed_mps": args["speed_mps"],
    "cd_method": method, "asas_dt_s": float(bs.traf.asastimer.dt_act) if args["asas"] else None,
    "pz_radius_m": args["pz_radius_m"] if args["asas"] else None,
    "lookahead_s": args["lookahead_s"] if args["asas"] else None,
    "peak_conflict_pairs": peak_conflicts, "conflict_pairs_total": len(bs.traf.cd.confpairs_all),
    "los_pairs_total": len(bs.traf.cd.lospairs_all), "mean_flown_m": round(flown, 2),
}), file=out)
'''


def side_m(uavs: int) -> float:
    """Side of the square holding `uavs` at UTSim's benchmark density (as `utsim bench` sizes it)."""
    return max(math.sqrt(uavs / PER_KM2) * 1000.0, MIN_SIDE_M)


def _venv_python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _run(what: str, cmd: list[str], timeout_s: float, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run `cmd` in its own process group, killed whole if it outlives `timeout_s`."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise BlueskyError(f"{what} took over {timeout_s:g} s and was killed") from exc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _works(python: Path) -> bool:
    if not python.exists():
        return False
    probe = _run("importing BlueSky", [str(python), "-I", "-c", "import bluesky.traffic, openap"], 120.0)
    return probe.returncode == 0


def ensure_venv(venv: Path = DEFAULT_VENV, timeout_s: float = 1800.0) -> Path:
    """The python of a venv where BlueSky imports, made and filled first if it is not there yet."""
    python = _venv_python(venv)
    if venv in _ready or _works(python):
        _ready.add(venv)
        return python
    log.info("installing %s into %s", REQUIREMENT, venv)
    steps = {"creating the venv": [sys.executable, "-m", "venv", str(venv)],
             "pip install": [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", REQUIREMENT]}
    for what, cmd in steps.items():
        done = _run(what, cmd, timeout_s)
        if done.returncode != 0:
            lines = (done.stderr or done.stdout).strip().splitlines()
            raise BlueskyError(f"cannot install {REQUIREMENT} into {venv}: {lines[-1] if lines else 'failed'}")
    if not _works(python):
        raise BlueskyError(f"{REQUIREMENT} was installed into {venv} but does not import")
    _ready.add(venv)
    return python


def measure(uavs: int, duration_s: float, asas: bool, venv: Path = DEFAULT_VENV, *, asas_dt_s: float = 1.0,
            timeout_s: float = 600.0, seed: int = 0) -> dict:
    """One BlueSky run of `uavs` aircraft for `duration_s` sim seconds; the driver's JSON object."""
    if uavs < 1 or duration_s <= 0 or asas_dt_s <= 0:
        raise BlueskyError("uavs, duration and asas-dt must be positive")
    venv = Path(venv).resolve()
    python = ensure_venv(venv)
    workdir = venv / "workdir"
    workdir.mkdir(parents=True, exist_ok=True)
    args = {"uavs": uavs, "duration_s": duration_s, "asas": asas, "asas_dt_s": asas_dt_s, "seed": seed,
            "workdir": str(workdir), "side_m": round(side_m(uavs), 1), "lat": 52.0, "lon": 4.0,
            "altitude_m": 50.0, "speed_mps": 5.0, "dt_s": 0.05, "aircraft_type": "M600",
            "pz_radius_m": 50.0, "pz_half_height_ft": 50.0, "lookahead_s": 20.0}
    done = _run(f"the BlueSky run of {uavs} aircraft", [str(python), "-I", "-c", DRIVER, json.dumps(args)], timeout_s,
                cwd=workdir)
    log.debug("BlueSky driver stderr:\n%s", done.stderr)
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        errors = done.stderr.strip().splitlines()
        raise BlueskyError(f"BlueSky run failed (exit {done.returncode}): {errors[-1] if errors else 'no output'}")
    return json.loads(lines[-1])


def describe(r: dict) -> str:
    """One human line for a case."""
    asas = (f"ASAS on ({r['cd_method']} every {r['asas_dt_s']:g} s, {r['pz_radius_m']:g} m zone, "
            f"peak {r['peak_conflict_pairs']:,} conflict pairs)" if r["asas"] else "ASAS off")
    return (f"BlueSky {r['bluesky_version']}: {r['uavs']:,} {r['aircraft_type']} in a {r['side_m'] / 1000:.2f} km square, "
            f"{asas}: {r['sim_s']:g} sim s in {r['wall_s']:.2f} wall s = {r['realtime_factor']:.2f} sim s per wall s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=int, required=True, help="number of aircraft")
    parser.add_argument("--duration", type=float, default=10.0, help="sim seconds to step (default 10)")
    parser.add_argument("--asas", choices=("on", "off", "both"), default="both", help="conflict detection")
    parser.add_argument("--asas-dt", type=float, default=1.0, help="conflict detection interval, s (default 1)")
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV, help="BlueSky's own venv")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall seconds allowed per run")
    parser.add_argument("--json", action="store_true", help="end with one JSON object of all cases")
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args()
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    cases = {"on": [True], "off": [False], "both": [False, True]}[args.asas]
    results = []
    try:
        for asas in cases:
            results.append(measure(args.uavs, args.duration, asas, args.venv, asas_dt_s=args.asas_dt,
                                   timeout_s=args.timeout))
            print(describe(results[-1]), flush=True)
    except BlueskyError as exc:
        print(f"benchmarks/bluesky_peer.py: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"cases": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
