"""`utsim run`: one scenario, end to end, on this machine.

Starts world, medium, one agent host and the recorder as separate OS processes that
talk over zenoh (peer mode, loopback, multicast scouting off: each process listens on
a free loopback port and connects to the ones started before it), waits for the run
to end, stops every process it started, and writes ``summary.json`` from the recording.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

from agents.config import AgentHostConfig
from agents.mavlink.config import MavlinkConfig
from cli import local_runs, services
from medium.config import MediumConfig
from readers.progress import ProgressLine, duration
from readers.summary import summarize
from recorder.config import RecorderConfig
from uspace.config import UspaceConfig
from utsim.errors import EXIT_LISTENER_TAKEN, RunError, UtsimError
from utsim.recording import parts, zstd_level_problem
from utsim.scenario import Scenario, load
from utsim.scenario.estimate import estimated_s
from utsim.scenario.model import AlgorithmRef
from utsim.scenario.values import Source
from utsim.service import EXIT_INTERRUPTED
from utsim.signals import handled
from utsim.zconfig import ZenohOptions, free_port, lease_for, loopback_endpoint
from viewer.config import ViewerConfig
from world.config import WorldConfig

log = logging.getLogger(__name__)

STOP_GRACE_S = 10.0
_PR_SET_PDEATHSIG = 1
ORPHANED_EXIT = 143
"""A child's exit code when `utsim run` died before the child could exec (as if SIGTERM had reached it)."""


@dataclass(frozen=True)
class RunOptions:
    scenario: str
    out_dir: str
    seed: int | None = None
    until_s: float | None = None
    control_period_s: float | None = None
    """Overrides the scenario's control period."""
    realtime: bool = False
    speed: float = 1.0
    pace: float | None = None
    """A lockstep run held to at most this many sim seconds per wall second."""
    run_id: str | None = None
    answer_timeout_s: float = 5.0
    log_level: str = "INFO"
    agent_hosts: int = 1
    """Agent host processes sharing the fleet (host i of K flies the UAVs with (id - 1) % K == i)."""
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    """The vehicles that get a MAVLink endpoint, and where they send (default: none)."""
    avoid: str | None = None
    """Sense-and-avoid algorithm name for every agent host, instead of the scenario's <avoidance>."""
    view_port: int | None = None
    """Also start the live view (`utsim view`) with its page on this port."""
    view_foxglove_port: int | None = None
    """And Foxglove live on this port (starts the view too)."""
    zstd_level: int | None = None
    """The recording's zstd level (None: the recorder's default)."""
    replace: bool = False
    """Replace an earlier run in `out_dir` (its recording, summary and logs); otherwise one there is an error."""
    keep_view: bool = False
    """With the view: keep it up after the run, showing its end, until SIGINT or SIGTERM."""


RUN_OUTPUTS = ("run.mcap", "summary.json", "logs", "utsim-logs", "report")
"""What a run (and `utsim logs` and `report` as the README runs them) leaves in its folder."""


MAVLINK_PORTS_WAIT_S = 60.0
START_ATTEMPTS = 5
"""How many times the services are started when one finds its picked port taken (EXIT_LISTENER_TAKEN)."""


@dataclass
class Child:
    role: str
    process: subprocess.Popen[bytes]
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


class _Stop(Exception):
    """SIGINT or SIGTERM reached `utsim run`."""


def _on_signal(signum: int, frame: FrameType | None) -> None:
    raise _Stop(signal.Signals(signum).name)


def _run_id(scenario_name: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9_-]", "-", scenario_name)[:40] or "run"
    return f"{stem}-{secrets.token_hex(3)}"


def dies_with(parent_pid: int) -> Callable[[], None]:
    """What a child runs before exec: get SIGTERM once `parent_pid` dies (Linux prctl PR_SET_PDEATHSIG).

    A parent that dies between the fork and the prctl sends no signal, so the child then checks that
    it is still the parent's and, if not, exits at once instead of becoming an orphan. The C function
    is looked up here, in the parent: between fork and exec a child of a threaded process (a Dask
    worker) should do no more than call it.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        prctl = None

    def before_exec() -> None:
        if prctl is not None:
            prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent_pid:
            os._exit(ORPHANED_EXIT)

    return before_exec


def _start(role: str, args: list[str], out: Path, log_level: str) -> Child:
    log_path = out / "logs" / f"{role}.log"
    stream = open(log_path, "wb")
    command = [sys.executable, "-m", "utsim", "--log-level", log_level, *args]
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=stream, stderr=subprocess.STDOUT,
                               start_new_session=True, preexec_fn=dies_with(os.getpid()))
    stream.close()
    log.debug("started %s (pid %d): %s", role, process.pid, " ".join(command))
    return Child(role, process, log_path)


def _stop(children: list[Child], grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM every child still running, then SIGKILL those that outlive the grace period."""
    for child in sorted(children, key=lambda c: c.role == "recorder"):
        if child.process.poll() is None:
            child.process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for child in children:
        try:
            child.process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            log.warning("%s did not stop within %.0f s; killing it", child.role, grace_s)
            child.process.kill()
            child.process.wait()


def _clear_earlier_run(out: Path, replace: bool) -> None:
    """An earlier run's outputs in `out` are an error, or (`replace`) removed, all of them, before anything starts."""
    earlier = [name for name in RUN_OUTPUTS if (out / name).exists()]
    earlier += [path.name for path in parts(out / "run.mcap")[1:]]  # what a recorder started again wrote
    if not earlier:
        return
    if not replace:
        raise RunError(f"{out} holds an earlier run ({', '.join(earlier)}): give another --out, "
                       "or --force to replace it")
    try:
        for name in earlier:
            path = out / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
    except OSError as exc:
        raise RunError(f"cannot replace the earlier run in {out}: {exc.strerror or exc}") from None


def run(options: RunOptions, watch: Callable[[list[Child]], None] | None = None) -> int:
    """Run one scenario; returns the process exit code. In steps: check what was asked (before any process
    starts), prepare the run's folder and its services' command lines, start them, wait for the run to end,
    summarise it."""
    scenario = _checked(options)
    launch = _prepared(options, scenario)
    children: list[Child] = []
    started = time.monotonic()
    interrupted = None
    with handled(_on_signal):
        try:
            _started(launch, children, options)
            _waited(launch, children, options, watch)
        except _Stop as stop:
            interrupted = str(stop)
            log.warning("%s: stopping every process", interrupted)
        finally:
            local_runs.withdraw(launch.announced)
            _stop([c for c in children if interrupted or not _kept(c, options)])
    wall_s = time.monotonic() - started
    kept = [c for c in children if _kept(c, options)]
    try:
        code = _finish(options, scenario, launch.run_id, launch.out, launch.mcap_path, children, wall_s, interrupted)
    except BaseException:
        _stop(kept)  # the run's own error (or Ctrl-C while summarising) first, not after a held view
        raise
    if kept and kept[0].process.poll() is None:
        _hold_view(kept[0], options)
    return code


def _checked(options: RunOptions) -> Scenario:
    """The scenario, once everything asked of the run is known to be possible (no process started yet)."""
    problem = zstd_level_problem(options.zstd_level) if options.zstd_level is not None else None
    if problem:
        raise RunError(problem)
    if options.agent_hosts < 1:
        raise RunError(f"a run needs at least one agent host, not {options.agent_hosts}")
    # a bad scenario, or a control period it cannot have, fails here, before any process starts
    scenario = load(options.scenario).with_control_period(options.control_period_s)
    _check_algorithms(scenario, options)
    _check_mavlink(scenario, options)
    _check_view_ports(options)
    return scenario


@dataclass
class _Launch:
    """A run ready to start: its folder, recording, id, each service's role and command line (the recorder last)."""

    out: Path
    mcap_path: Path
    run_id: str
    specs: list[tuple[str, list[str]]]
    estimate_s: float
    world_endpoint: str = ""
    """Where the world of the last start listens."""
    announced: Path | None = None
    """Where the run was announced to this machine's `utsim view` (the last start's)."""


def _prepared(options: RunOptions, scenario: Scenario) -> _Launch:
    """The run's folder (an earlier run's outputs cleared, with --force) and its services' command lines."""
    out = Path(options.out_dir)
    _clear_earlier_run(out, options.replace)
    try:
        (out / "logs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"cannot write the run to {out}: {exc.strerror or exc}") from None
    mcap_path = out / "run.mcap"
    run_id = options.run_id or _run_id(scenario.name)
    hosts = options.agent_hosts

    def stats(role: str) -> str:
        return str(out / "logs" / f"{role}.stats.json")

    def host(name: str, share: tuple[int, int]) -> list[str]:
        ports_file = out / "logs" / f"mavlink-{name}.json"  # it writes its endpoints there (_started clears it)
        return services.agents_args(AgentHostConfig(
            run_id=run_id, name=name, share_index=share[0], share_count=share[1], mavlink=options.mavlink,
            mavlink_ports_file=str(ports_file) if options.mavlink.enabled else None, stats_path=stats(name),
            avoid=options.avoid))

    world = WorldConfig(scenario_path=str(Path(options.scenario).resolve()), run_id=run_id, seed=options.seed,
                        until_s=options.until_s, control_period_s=options.control_period_s, realtime=options.realtime,
                        speed=options.speed, pace=options.pace, expect=(("agents", hosts), ("medium", 1), ("recorder", 1),
                                                                  *([("uspace", 1)] if scenario.airspace.uspace else [])),
                        answer_timeout_s=options.answer_timeout_s, stats_path=stats("world"),
                        progress_path=str(out / "logs" / "progress.json"))
    recorder = RecorderConfig(run_id=run_id, out_path=str(mcap_path), stats_path=stats("recorder"),
                              zstd_level=RecorderConfig.zstd_level if options.zstd_level is None else options.zstd_level)
    specs = [
        ("world", services.world_args(world)),
        ("medium", services.medium_args(MediumConfig(run_id=run_id, stats_path=stats("medium")))),
        *([("uspace", services.uspace_args(UspaceConfig(run_id=run_id, stats_path=stats("uspace"))))]
          if scenario.airspace.uspace is not None else []),
        *([("agents", host("agents", (0, 0)))] if hosts == 1 else
          [(f"agents-{i}", host(f"agents-{i}", (i, hosts))) for i in range(hosts)]),
        ("recorder", services.recorder_args(recorder)),
    ]
    if options.view_port is not None or options.view_foxglove_port is not None:
        specs.insert(len(specs) - 1, ("viewer", _viewer_args(options, run_id)))  # the recorder stays last
    return _Launch(out, mcap_path, run_id, specs, options.until_s or estimated_s(scenario))


def _started(launch: _Launch, children: list[Child], options: RunOptions) -> None:
    """Every service into `children` (the one list the clean-up stops, also after a failure part-way), each
    listening on a port of its own and connected to those started before it; the run announced to this
    machine. What an earlier attempt left (its MAVLink ports, its progress, its recorder's file) is removed
    first."""
    children.clear()
    out = launch.out
    for stale in [*(out / "logs").glob("mavlink-*.json"), out / "logs" / "progress.json", *parts(launch.mcap_path)]:
        stale.unlink(missing_ok=True)
    endpoints = [loopback_endpoint(free_port()) for _ in launch.specs]
    for index, (role, args) in enumerate(launch.specs):
        children.append(_start(role, args + ZenohOptions(listen=(endpoints[index],), connect=tuple(endpoints[:index]),
                                                         lease_s=lease_for(options.answer_timeout_s)).to_args(),
                               out, options.log_level))
    launch.world_endpoint = endpoints[0]
    launch.announced = local_runs.announce(launch.run_id, endpoints[0])


def _waited(launch: _Launch, children: list[Child], options: RunOptions,
            watch: Callable[[list[Child]], None] | None) -> None:
    """Until the run ends: its progress on a terminal, started again (up to START_ATTEMPTS) when another program
    took a service's port before it bound it; then the services given STOP_GRACE_S to end by themselves."""
    print(f"utsim run: run {launch.run_id}, world on {launch.world_endpoint} (watch it: utsim view)", file=sys.stderr)
    restarts = 0
    line = _RunProgress(launch.out / "logs" / "progress.json", launch.estimate_s)
    while True:
        _watch_run(children, options, launch.out, options.agent_hosts, watch, line)
        taken = [c.role for c in children if c.process.poll() == EXIT_LISTENER_TAKEN]
        if not taken or restarts == START_ATTEMPTS - 1:
            break
        # another program took a port between our pick and the service's bind; nothing has run yet
        restarts += 1
        _stop(children)
        _started(launch, children, options)
        print(f"utsim run: the port of {', '.join(taken)} was taken; started again with "
              f"the world on {launch.world_endpoint}", file=sys.stderr)
    deadline = time.monotonic() + STOP_GRACE_S
    for child in children[1:]:
        if _kept(child, options):
            continue
        try:
            child.process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass


def _kept(child: Child, options: RunOptions) -> bool:
    return child.role == "viewer" and options.keep_view


def _hold_view(viewer: Child, options: RunOptions) -> None:
    """The run is over; its view stays up, showing the end, until SIGINT or SIGTERM (or it exits)."""
    print(f"utsim run: the view stays on http://127.0.0.1:{options.view_port or 8080}/ showing the end of the run; "
          "Ctrl-C closes it", file=sys.stderr)
    with handled(_on_signal):
        try:
            while viewer.process.poll() is None:
                time.sleep(0.2)
        except _Stop:
            pass
        finally:
            _stop([viewer])


def _finish(options: RunOptions, scenario: Scenario, run_id: str, out: Path, mcap_path: Path,
            children: list[Child], wall_s: float, interrupted: str | None) -> int:
    """summary.json, and what the run tells its user at the end; the exit code."""
    codes = {c.role: c.process.returncode for c in children if c.process.returncode is not None}
    failed = [c for c in children if c.process.returncode not in (0, None)]  # a kept view still up is neither
    if not mcap_path.exists():
        raise RunError(f"no recording was written; recorder log:\n{children[-1].tail()}")
    summarising = ProgressLine("utsim run: ")
    megabytes = mcap_path.stat().st_size / 1e6
    summarising.show(f"summarising the recording ({megabytes:.{1 if megabytes < 10 else 0}f} MB) into summary.json",
                     force=True)
    summary_started = time.monotonic()
    summary = summarize(mcap_path, wall_s)
    summary["summary_wall_s"] = round(time.monotonic() - summary_started, 3)
    summarising.end()
    summary["run_id"] = run_id
    summary["exit_codes"] = codes
    flown_s = _flown_s(out)
    step_s = summary["control_period_s"] or 0.0
    if flown_s is not None and flown_s > summary["sim_time_s"] + step_s / 2:  # the world flew on after the last frame
        summary["unrecorded_s"].append([round(summary["sim_time_s"] + step_s, 9), flown_s])
    if interrupted:
        summary["interrupted"] = interrupted
        summary["end_reason"] = summary["end_reason"] or f"interrupted ({interrupted})"
    if options.mavlink.enabled:
        summary["mavlink"] = _mavlink_ports(out, 0) or []
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if interrupted:
        return EXIT_INTERRUPTED
    if failed:
        for child in failed:
            print(f"utsim run: {child.role} exited with code {child.process.returncode}; "
                  f"last lines of {child.log_path}:\n{child.tail()}", file=sys.stderr)
        return 1
    print(f"utsim run: {scenario.name} finished at t={summary['sim_time_s']:.2f} s "
          f"({summary['end_reason']}) in {duration(wall_s)}, summarised in {duration(summary['summary_wall_s'])}; "
          f"recording {mcap_path}", file=sys.stderr)
    return 0



def _flown_s(out: Path) -> float | None:
    """How far the world flew (its progress file's last word), None when it left none."""
    try:
        return float(json.loads((out / "logs" / "progress.json").read_text())["sim_time_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


class _RunProgress:
    """On a terminal, the run's progress line from the world's progress file."""

    def __init__(self, path: Path, estimate_s: float) -> None:
        self.path = path
        self.estimate_s = estimate_s
        self.line = ProgressLine("utsim run: ")

    def update(self, force: bool = False) -> None:
        if not self.line.enabled:
            return
        try:
            progress = json.loads(self.path.read_text())
            sim_s, wall_s = float(progress["sim_time_s"]), float(progress["wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            return
        rate = sim_s / wall_s if wall_s > 0 else 0.0
        text = f"t={sim_s:.1f} s"
        if self.estimate_s > 0:
            text += f" of about {self.estimate_s:.0f} s"
        text += f", {rate:.1f}x real time, {progress.get('done', 0)}/{progress.get('uavs', 0)} UAVs done"
        if rate > 0 and self.estimate_s > sim_s:
            text += f", about {duration((self.estimate_s - sim_s) / rate)} left"
        self.line.show(text, force)


def _watch_run(children: list[Child], options: RunOptions, out: Path, hosts: int,
               watch: Callable[[list[Child]], None] | None, progress: _RunProgress | None = None) -> None:
    """Until the world exits or another service but the recorder fails: print the MAVLink ports once they are
    known, and the progress line."""
    world = children[0]
    mavlink_pending = options.mavlink.enabled
    mavlink_deadline = time.monotonic() + MAVLINK_PORTS_WAIT_S
    while world.process.poll() is None:
        if mavlink_pending and ((ports := _mavlink_ports(out, hosts)) is not None or
                                time.monotonic() > mavlink_deadline):
            mavlink_pending = False
            _print_mavlink_ports(ports)
        failed = [c.role for c in children[1:] if c.process.poll() not in (None, 0)]
        if failed and (failed != ["recorder"] or not (out / "logs" / "progress.json").exists()):
            return  # (a recorder gone once the run ticks: the world waits --timeout for it, then ends the run)
        if watch is not None:
            watch(children)
        if progress is not None:
            progress.update()
        time.sleep(0.05)
    if progress is not None:
        progress.update(force=True)  # the world's last word: where the run ended
        progress.line.end()


def _check_view_ports(options: RunOptions) -> None:
    """The view's page and Foxglove ports must be free now, before anything starts (RunError naming the port)."""
    if options.view_port is None and options.view_foxglove_port is None:
        return
    for option, port in (("--view", options.view_port or 8080), ("--foxglove-port", options.view_foxglove_port)):
        if port is None:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError as exc:
                raise RunError(f"{option} {port}: the port is taken ({exc.strerror}); give another") from None


def _viewer_args(options: RunOptions, run_id: str) -> list[str]:
    """`utsim view` for this run: a passive consumer that stops when the run ends."""
    config = ViewerConfig(run_id=run_id, port=options.view_port or 8080, foxglove_port=options.view_foxglove_port,
                          scenario_path=str(Path(options.scenario).resolve()), exit_on_end=not options.keep_view)
    page = f"http://127.0.0.1:{config.port}/"
    fox = f", Foxglove live on ws://127.0.0.1:{options.view_foxglove_port}" if options.view_foxglove_port else ""
    print(f"utsim run: live view on {page}{fox}", file=sys.stderr)
    return services.viewer_args(config)


def _check_algorithms(scenario: Scenario, options: RunOptions) -> None:
    """Find and make the scenario's sense-and-avoid and planner now (ScenarioError), not in the agent hosts."""
    from utsim.plugins import AVOIDANCE_GROUP, PLANNER_GROUP
    from utsim.plugins import load as load_algorithm

    folder = Path(options.scenario).resolve().parent
    avoidance = AlgorithmRef(name=options.avoid, source=Source("--avoid", None)) if options.avoid \
        else scenario.avoidance
    for ref, group in ((avoidance, AVOIDANCE_GROUP), (scenario.planner, PLANNER_GROUP)):
        if ref is not None:
            load_algorithm(ref, group, folder)


def _check_mavlink(scenario: Scenario, options: RunOptions) -> None:
    """The vehicles `--mavlink` names must be the scenario's (AgentError), checked before any process starts."""
    from agents.mavlink.config import selected

    selected(options.mavlink.select, [uav.name for uav in scenario.uavs])


def _mavlink_ports(out: Path, hosts: int) -> list[dict[str, object]] | None:
    """The MAVLink endpoints every agent host wrote, by vehicle index; None until `hosts` of them have."""
    ports: list[dict[str, object]] = []
    files = sorted((out / "logs").glob("mavlink-*.json"))
    if len(files) < hosts:
        return None
    for path in files:
        try:
            entries = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        ports += entries if isinstance(entries, list) else []
    return sorted(ports, key=lambda p: int(p.get("index", 0)))  # type: ignore[call-overload]


def _print_mavlink_ports(ports: list[dict[str, object]] | None) -> None:
    if not ports:
        print("utsim run: no MAVLink endpoint was opened", file=sys.stderr)
        return
    for p in ports:
        where = f"listening on udp port {p['port']}" if p.get("server") else \
            f"udp port {p['port']} sending to {', '.join(map(str, p['targets']))}"  # type: ignore[call-overload]
        print(f"utsim run: MAVLink vehicle {p['index']} ({p['name']}) system id {p['sysid']}: {where}",
              file=sys.stderr)


__all__ = ["RunOptions", "run", "UtsimError"]
