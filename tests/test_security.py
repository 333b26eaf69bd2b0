"""Security of a distributed run: TLS, credentials, access control, owned commands, MAVLink signing.

Every service is started by hand on tls/ endpoints on loopback with the files `utsim secure-config`
writes. A client without a certificate or with one from another authority never gets into the
run; an agent host that publishes on another host's or the world's keys is denied by the receiving
instance, while its own keys pass; the world ignores commands for UAVs the sender does not fly; a
ground station in another network namespace is obeyed only when it signs with the vehicle's key.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh
from cryptography import x509
from helpers import netns
from helpers.commands import BASIC, rid, start, start_argv, utsim
from helpers.recordings import assert_same_payloads
from pymavlink.dialects.v20 import common as mav

from cli.security import fleet_split, write_run_configs
from utsim import geo, participant
from utsim.errors import UtsimError
from utsim.keys import Keys
from utsim.messages import MOTORS, POWERED, AgentStep, JoinReply, StateFrame
from utsim.recording import decoded
from utsim.scenario import load
from utsim.seal import RunSeal, from_join
from utsim.zconfig import ZenohOptions, free_port, make_config

HOSTS = ["agents-a", "agents-b"]


def _tls(port: int) -> str:
    return f"tls/127.0.0.1:{port}"


def _configs(out: Path, run_id: str, world_port: int) -> dict[str, Path]:
    """The run's files written by the real command, as a user would."""
    result = utsim(["secure-config", "--out", str(out), "--run-id", run_id, "--hosts", ",".join(HOSTS),
                    "--world-endpoint", _tls(world_port), "--scenario", str(BASIC)], timeout_s=60)
    assert result.returncode == 0, result.stderr
    files = dict(line.split("\t") for line in result.stdout.splitlines())
    return {name: Path(path) for name, path in files.items()}


def _with(config: Path, out: Path, **changes: object) -> Path:
    """A copy of a JSON5 config with `changes` (slash paths) applied."""
    data = json.loads(config.read_text())
    for path, value in changes.items():
        node = data
        *parents, last = path.split("/")
        for part in parents:
            node = node[part]
        node[last] = value
    out.write_text(json.dumps(data))
    return out


def _wait_for_text(path: Path, text: str, count: int, proc: subprocess.Popen[bytes], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists() or path.read_text().count(text) < count:
        assert time.monotonic() < deadline and proc.poll() is None, path.read_text()[-3000:]
        time.sleep(0.1)


def _stop(procs: dict[str, subprocess.Popen[bytes]]) -> None:
    for proc in procs.values():
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _by_hand_run(out: Path, run_id: str, secure: bool) -> Path:
    """World, medium, recorder and two agent hosts started by hand on loopback; over TLS with ACL when `secure`.

    A secure service has a TLS-only configuration and tls/ endpoints: it cannot speak plain TCP at all.
    """
    out.mkdir()
    scheme = "tls" if secure else "tcp"
    world_port = free_port()
    world_ep = f"{scheme}/127.0.0.1:{world_port}"
    cfg = _configs(out / "cfg", run_id, world_port) if secure else {}

    peers = [world_ep]

    def service(name: str, *args: str) -> subprocess.Popen[bytes]:
        """Each service connects to every one started before it: a full mesh, as `utsim run` builds."""
        config = ["--zenoh-config", str(cfg[name])] if secure else []
        own = f"{scheme}/127.0.0.1:{free_port()}"
        connect = [arg for ep in peers for arg in ("--connect", ep)]
        if args[0] != "agents":
            peers.append(own)
        return start([*args, "--run-id", run_id, *config, *connect, "--listen", own], out / f"{name}.log")

    config = ["--zenoh-config", str(cfg["world"])] if secure else []
    procs = {"world": start(["world", str(BASIC), "--run-id", run_id, "--seed", "1", *config, "--listen", world_ep,
                             "--expect", "agents:2", "--expect", "medium", "--expect", "recorder"],
                            out / "world.log")}
    try:
        procs["medium"] = service("medium", "medium")
        procs["recorder"] = service("recorder", "recorder", "--out", str(out / "run.mcap"))
        for index, host in enumerate(HOSTS):
            procs[host] = service(host, "agents", "--name", host, "--share", f"{index}/{len(HOSTS)}")
        codes = {name: proc.wait(180) for name, proc in procs.items()}
    finally:
        _stop(procs)
    assert codes == dict.fromkeys(procs, 0), {n: (out / f"{n}.log").read_text()[-2000:] for n in procs}
    world_log = (out / "world.log").read_text()
    assert world_log.count("joined") == 4 and "lost" not in world_log
    return out / "run.mcap"


def test_a_lockstep_run_over_tls_with_certificates_and_acl_records_the_same_as_the_plain_run(
        tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("secure-run")
    no_orphans.append(run_id)
    plain = _by_hand_run(tmp_path / "plain", run_id, secure=False)
    secure = _by_hand_run(tmp_path / "secure", run_id, secure=True)
    assert_same_payloads(plain, secure)


def test_a_plain_tcp_endpoint_with_a_tls_only_config_is_refused_clearly(tmp_path: Path) -> None:
    cfg = write_run_configs(tmp_path, "tcp-refused", HOSTS)
    options = ZenohOptions(connect=("tcp/127.0.0.1:7447",), config_file=str(cfg["agents-a"]))
    with pytest.raises(UtsimError, match=r"'tcp/127.0.0.1:7447' uses 'tcp'.*tls/127.0.0.1:7447"):
        make_config(options)


def test_a_zenoh_config_files_mode_and_scouting_stand_unless_given_on_the_command_line(tmp_path: Path) -> None:
    from utsim import zconfig

    path = tmp_path / "client.json5"
    path.write_text('{ mode: "client", scouting: { multicast: { enabled: true } } }')

    def chosen(options: ZenohOptions) -> tuple[str, bool]:
        config = make_config(options)
        return json.loads(config.get_json("mode")), json.loads(config.get_json("scouting/multicast/enabled"))

    assert chosen(ZenohOptions(config_file=str(path))) == ("client", True)
    assert chosen(ZenohOptions(config_file=str(path), mode="peer")) == ("peer", True)
    assert chosen(ZenohOptions()) == ("peer", False)  # no file: peer, explicit endpoints only
    import argparse

    parser = argparse.ArgumentParser()
    zconfig.add_arguments(parser)
    options = zconfig.options_from_args(parser.parse_args(["--zenoh-config", str(path)]))
    assert chosen(options) == ("client", True)
    assert "--mode" not in options.to_args()  # a child started from these options reads the file's mode too


def test_a_kept_authority_signs_the_next_run_and_a_mismatched_key_is_refused(tmp_path: Path) -> None:
    _configs(tmp_path / "first", "run-1", free_port())
    ca, ca_key = tmp_path / "first" / "ca.pem", tmp_path / "first" / "ca-key.pem"
    result = utsim(["secure-config", "--out", str(tmp_path / "second"), "--run-id", "run-2", "--hosts", "h",
                    "--ca", str(ca), "--ca-key", str(ca_key)], timeout_s=60)
    assert result.returncode == 0, result.stderr
    authority = x509.load_pem_x509_certificate(ca.read_bytes())
    for name in ("world", "medium", "recorder", "h"):
        own = tmp_path / "second" / name
        x509.load_pem_x509_certificate((own / f"{name}.pem").read_bytes()).verify_directly_issued_by(authority)
        assert (own / "ca.pem").read_bytes() == ca.read_bytes()
    _configs(tmp_path / "other", "run-3", free_port())
    result = utsim(["secure-config", "--out", str(tmp_path / "third"), "--run-id", "run-3", "--hosts", "h",
                    "--ca", str(ca), "--ca-key", str(tmp_path / "other" / "ca-key.pem")], timeout_s=60)
    assert result.returncode == 2 and "is not the private key of" in result.stderr


def test_each_services_folder_holds_its_own_credentials_and_no_one_elses(tmp_path: Path) -> None:
    """What is copied to a machine: the authority's certificate, its own certificate, key and configuration.

    The authority's key stays in the top folder; no folder holds another service's key or a password.
    """
    written = _configs(tmp_path, "own-only", free_port())
    keys = {name: (path.parent / f"{name}-key.pem").read_bytes() for name, path in written.items()}
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["ca-key.pem", "ca.pem"]
    for name, path in written.items():
        folder = path.parent
        assert folder == tmp_path / name
        assert {p.name for p in folder.iterdir()} == {"ca.pem", f"{name}.pem", f"{name}-key.pem", f"{name}.json5"}
        held = b"".join(p.read_bytes() for p in folder.iterdir())
        assert not any(keys[other] in held for other in written if other != name)
        config = json.loads(path.read_text())
        assert "auth" not in config["transport"] and config["transport"]["link"]["tls"]["enable_mtls"]
        assert str(tmp_path / name) in config["transport"]["link"]["tls"]["connect_private_key"]


@pytest.mark.parametrize("intruder", ["no certificate", "certificate from another authority"])
def test_a_client_with_bad_credentials_cannot_join(intruder: str, tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("secure-intruder")
    no_orphans.append(run_id)
    world_port = free_port()
    cfg = _configs(tmp_path / "cfg", run_id, world_port)
    if intruder == "no certificate":
        bad = _with(cfg["agents-a"], tmp_path / "bad.json5", **{"transport/link/tls/enable_mtls": False})
    else:
        other = _configs(tmp_path / "other", run_id, world_port)  # same names, another CA
        bad = other["agents-a"]
    world_log = tmp_path / "world.log"
    world = start(["world", str(BASIC), "--run-id", run_id, "--zenoh-config", str(cfg["world"]),
                   "--listen", _tls(world_port), "--expect", "agents:1", "--start-timeout", "120"], world_log)
    try:
        _wait_for_text(world_log, "world of", 1, world)  # the world is up and answering joins
        result = utsim(["agents", "--run-id", run_id, "--name", "agents-a", "--zenoh-config", str(bad),
                        "--connect", _tls(world_port), "--listen", _tls(free_port()), "--join-timeout", "4"],
                       timeout_s=60)
        assert result.returncode == 2
        assert "no world answered" in result.stderr
        assert "joined" not in world_log.read_text()
        # zenoh's own log names the refused handshake, in plain text
        assert "zenoh_link_tls" in world_log.read_text() and "\x1b[" not in world_log.read_text()
        # the world was there all along: the same host with its real credentials is admitted at once
        with _session(cfg["agents-a"], connect=_tls(world_port)) as session:
            reply = participant.join(session, Keys(run_id), "agents", "agents-a", timeout_s=20)
        assert isinstance(reply, JoinReply) and reply.accepted and len(reply.owned_ids) > 0
    finally:
        world.kill()
        world.wait()


@contextmanager
def _session(config: Path, *, connect: str | Sequence[str] = (), listen: str | None = None) -> Iterator[zenoh.Session]:
    """A session with one service's configuration (the attacker or victim in a test)."""
    options = ZenohOptions(connect=(connect,) if isinstance(connect, str) else tuple(connect),
                           listen=(listen,) if listen else (), config_file=str(config))
    session = zenoh.open(make_config(options))
    try:
        yield session
    finally:
        session.close()


class _Heard:
    """Every sample and liveliness token a session receives under the run's prefix."""

    def __init__(self, session: zenoh.Session, keys: Keys, marker: str) -> None:
        self.keys: list[str] = []
        self.tokens: list[str] = []
        self.marker = marker
        self.done = threading.Event()
        self._sub = session.declare_subscriber(keys.everything, self._on_sample)
        self._live = session.liveliness().declare_subscriber(keys.any_alive, self._on_token)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.keys.append(str(sample.key_expr))
        if str(sample.key_expr) == self.marker:
            self.done.set()

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.tokens.append(str(sample.key_expr))


def _wait_peers(session: zenoh.Session, count: int) -> None:
    deadline = time.monotonic() + 20
    while len(list(session.info.peers_zid())) < count:
        assert time.monotonic() < deadline, "peers did not connect"
        time.sleep(0.05)


def test_with_access_control_an_agent_host_publishes_only_on_its_own_keys(tmp_path: Path) -> None:
    run_id = rid("acl-check")
    keys = Keys(run_id)
    split = fleet_split([u.id for u in load(BASIC).uavs], HOSTS)
    theirs, mine = split["agents-a"][0], split["agents-b"][0]
    world_port, victim_port = free_port(), free_port()
    cfg = _configs(tmp_path / "cfg", run_id, world_port)
    own = [keys.step("agents", "agents-b"), keys.agent_events("agents-b"), keys.mavlink(mine, "out")]
    marker = f"{keys.prefix}/agents/agents-b/last"
    probe = f"{keys.prefix}/agents/agents-b/probe"
    forbidden = [keys.step("agents", "agents-a"), keys.agent_events("agents-a"), keys.state, keys.events, keys.end,
                 keys.deliveries("medium", "agents-a"), keys.step("medium", "medium"), keys.mavlink(theirs, "out"),
                 keys.mavlink(theirs, "in"), f"{keys.prefix}/anything/else"]
    with _session(cfg["world"], listen=_tls(world_port)) as world, \
            _session(cfg["agents-a"], connect=_tls(world_port), listen=_tls(victim_port)) as victim:
        heard = {"world": _Heard(world, keys, marker), "agents-a": _Heard(victim, keys, marker)}
        joins = world.declare_queryable(keys.join, lambda query: query.reply(query.key_expr, b"admitted"))
        # connected to both, so each victim receives straight from the attacker and filters it itself
        with _session(cfg["agents-b"], connect=[_tls(world_port), _tls(victim_port)]) as attacker:
            _wait_peers(attacker, 2)
            deadline = time.monotonic() + 10
            while not all(probe in ear.keys for ear in heard.values()):  # both victims' subscriptions arrived
                assert time.monotonic() < deadline, "the victims never heard the attacker's probe"
                attacker.put(probe, b"")
                time.sleep(0.05)
            tokens = [attacker.liveliness().declare_token(keys.alive("agents", "agents-a")),
                      attacker.liveliness().declare_token(keys.alive("world", "world")),
                      attacker.liveliness().declare_token(keys.alive("agents", "agents-b"))]
            for key in [*forbidden, *own, marker]:
                attacker.put(key, b"\x00")
            for name, ear in heard.items():
                assert ear.done.wait(10), f"{name} never heard the attacker's own keys: {ear.keys}"
            while any(keys.alive("agents", "agents-b") not in ear.tokens for ear in heard.values()):
                assert time.monotonic() < deadline + 10, {n: e.tokens for n, e in heard.items()}
                time.sleep(0.05)
            for token in tokens:
                token.undeclare()
            # joins: asked under its own name only, so the run's secret reaches no one it was not issued to
            answered = {who: [r.ok is not None for r in attacker.get(keys.join_as(*who.split("/")), timeout=2.0)]
                        for who in ("agents/agents-b", "agents/agents-a", "recorder/spy", "medium/medium")}
            assert answered == {"agents/agents-b": [True], "agents/agents-a": [], "recorder/spy": [],
                                "medium/medium": []}
            joins.undeclare()
    for name, ear in heard.items():
        after_probes = [k for k in ear.keys if k != probe]
        assert after_probes == [*own, marker], name  # every forbidden sample denied, own ones in order
        assert keys.alive("agents", "agents-a") not in ear.tokens and keys.alive("world", "world") not in ear.tokens


def test_mavlink_signing_from_a_ground_station_on_another_host(tmp_path: Path, no_orphans: list[str]) -> None:
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)
    run_id = rid("signed-gcs")
    no_orphans.append(run_id)
    key = "5a" * 32
    origin = load(BASIC).origin
    target, elsewhere = np.array([0.0, 40.0, 20.0]), np.array([0.0, -40.0, 20.0])
    lat, lon, alt = (float(v) for v in geo.enu_to_geodetic(origin, target))
    bad_lat, bad_lon, _ = (float(v) for v in geo.enu_to_geodetic(origin, elsewhere))
    with netns.two_hosts("us", subnet="10.231.9") as (a, b):
        port = 14600
        run = start_argv(a.command([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path / "run"),
                                    "--speed", "4", "--until", "60", "--run-id", run_id, "--mavlink", "0",
                                    "--mavlink-server", str(port), "--mavlink-bind", a.address,
                                    "--mavlink-key", key]), tmp_path / "run.log")
        try:
            gcs = subprocess.run(b.command([sys.executable, str(Path(__file__).with_name("signed_gcs.py")), a.address,
                                            str(port), key, str(round(lat * 1e7)), str(round(lon * 1e7)), str(alt),
                                            str(round(bad_lat * 1e7)), str(round(bad_lon * 1e7))]),
                                 capture_output=True, text=True, timeout=150)
            code = run.wait(150)
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
    assert gcs.returncode == 0, gcs.stderr
    heard = json.loads(gcs.stdout.splitlines()[-1])
    assert heard["heartbeat"], "no heartbeat across the link"
    assert heard["signed"] == mav.MAV_RESULT_ACCEPTED
    assert heard["unsigned"] is None and heard["wrong_key"] is None  # refused: never acknowledged
    assert code == 0, (tmp_path / "run.log").read_text()[-2000:]
    agents_log = (tmp_path / "run" / "logs" / "agents.log").read_text()
    rejected = [int(n) for n in re.findall(r"'rejected_signature': (\d+)", agents_log)]
    assert rejected and rejected[-1] >= 2, agents_log[-2000:]
    *_, (_, last) = decoded(tmp_path / "run" / "run.mcap", "StateFrame")
    row = int(np.flatnonzero(last.ids == 1)[0])
    assert np.linalg.norm(last.position[row] - target) < 0.5  # the signed command was obeyed, the others not


def test_the_world_refuses_and_counts_commands_for_uavs_the_sender_does_not_fly(tmp_path: Path,
                                                                                 no_orphans: list[str]) -> None:
    """A joined host (share 0/2: UAVs 1 and 3) sends UAV 1 and UAV 2 climbing at 10 m/s; only UAV 1 obeys."""
    run_id = rid("foreign-commands")
    no_orphans.append(run_id)
    keys = Keys(run_id)
    world_ep = f"tcp/127.0.0.1:{free_port()}"
    world_log = tmp_path / "world.log"
    world = start(["world", str(BASIC), "--run-id", run_id, "--listen", world_ep, "--expect", "agents:1",
                   "--until", "2"], world_log)
    frames: list[StateFrame] = []
    ended = threading.Event()
    try:
        with zenoh.open(make_config(ZenohOptions(connect=(world_ep,)))) as session:
            step_key = keys.step("agents", "agents-a")
            step_pub = session.declare_publisher(step_key)
            seals: list[RunSeal] = []

            def answer(sample: zenoh.Sample) -> None:
                frame = StateFrame.decode(sample.payload.to_bytes())
                frames.append(frame)
                up = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]], np.float32)
                step = AgentStep(frame.tick, "agents-a", np.array([1, 2], np.uint32), up,
                                 np.array([POWERED | MOTORS, POWERED | MOTORS], np.uint32),
                                 np.ones(2, np.float32)).encode()
                step_pub.put(step, attachment=seals[0].attachment(step_key, frame.sim_time_ns, step))

            handles = [session.declare_subscriber(keys.state, answer),
                       session.declare_subscriber(keys.end, lambda _: ended.set())]
            reply = participant.join(session, keys, "agents", "agents-a", share_index=0, share_count=2, timeout_s=60)
            seals.append(from_join(reply.run_key))
            assert sorted(reply.owned_ids) == [1, 3]
            token = participant.declare_alive(session, keys, "agents", "agents-a")
            assert ended.wait(120), world_log.read_text()[-2000:]
            token.undeclare()
            for handle in handles:
                handle.undeclare()
        assert world.wait(60) == 0, world_log.read_text()[-2000:]
    finally:
        if world.poll() is None:
            world.kill()
            world.wait()
    first, last = frames[0], frames[-1]

    def height(frame: StateFrame, uav_id: int) -> float:
        return float(frame.position[int(np.flatnonzero(frame.ids == uav_id)[0]), 2])

    assert height(last, 1) - height(first, 1) > 5.0  # its own UAV climbs
    assert height(last, 2) - height(first, 2) < 0.5  # the other host's UAV does not
    refused = re.findall(r"agents/agents-a sent commands for (\d+) UAVs it does not fly", world_log.read_text())
    assert len(refused) >= len(frames) - 1 and set(refused) == {"1"}


def test_secure_config_warns_of_a_service_other_machines_cannot_reach(tmp_path: Path) -> None:
    base = ["secure-config", "--run-id", "r", "--hosts", "a", "--address", "world=10.0.0.1", "--address", "a=10.0.0.2"]
    partial = utsim([*base, "--out", str(tmp_path / "partial")], timeout_s=60)
    assert partial.returncode == 0, partial.stderr
    warned = [line.split("warning: ")[1].split()[0] for line in partial.stderr.splitlines() if "warning: " in line]
    assert warned == ["medium", "recorder"], partial.stderr
    full = utsim([*base, "--address", "medium=10.0.0.1", "--address", "recorder=10.0.0.1",
                  "--out", str(tmp_path / "full")], timeout_s=60)
    assert full.returncode == 0 and "warning" not in full.stderr
    local = utsim(["secure-config", "--run-id", "r", "--hosts", "a", "--out", str(tmp_path / "local")], timeout_s=60)
    assert local.returncode == 0 and "warning" not in local.stderr  # one machine: localhost is right


def test_a_uspace_service_publishes_and_answers_queries_on_its_own_keys_only(tmp_path: Path) -> None:
    written = write_run_configs(tmp_path, "r1", ["agents"], uspaces=["uspace"])
    assert set(written) == {"world", "medium", "recorder", "agents", "uspace"}
    acl = json.loads(written["uspace"].read_text())["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["uspace-publish"]["key_exprs"] == ["utsim/r1/uspace/uspace/**"]
    assert rules["uspace-queryables"]["key_exprs"] == ["utsim/r1/uspace/uspace/**"]
    assert set(rules["uspace-queryables"]["messages"]) == {"declare_queryable", "reply"}
    own = next(p for p in acl["policies"] if p["id"] == "uspace-own")
    assert own["subjects"] == ["uspace"] and "uspace-queryables" in own["rules"]
    assert not any("queryables" in p["rules"] for p in acl["policies"] if p["id"] in ("agents-own", "medium-own"))
    ids = [r["id"] for r in acl["rules"]]
    assert len(ids) == len(set(ids)) and "uspace-join" in own["rules"]  # zenoh refuses a list with a rule twice
