"""Zenoh configuration files for a run across machines: mutual TLS and access control.

``write_run_configs`` writes, into one directory, the authority and one folder per service
holding all that service's machine needs, and nothing of any other service:

==================================  ==================================================
``ca.pem``, ``ca-key.pem``          the run's certificate authority (or the one given,
                                    reused): the key stays on the operator's machine
``<name>/ca.pem``                   the authority's certificate, which every peer's
                                    certificate is checked against
``<name>/<name>.pem``, ``-key.pem`` the service's certificate (common name = its name)
``<name>/<name>.json5``             its zenoh configuration
==================================  ==================================================

Every link is mutual TLS: each end presents the certificate the run's authority issued to
its service and checks the other's against the authority. That is the whole of a service's
credentials, so a machine holds its own and no one else's. (Zenoh's user/password
authentication is not used: in a mesh of peers each would have to hold every other
service's password, in the same folder as its key, adding nothing but copies of secrets.)

Every configuration holds the same access-control list. Each zenoh instance applies it to
what its peers send it (``ingress``), matching a peer by the common name of the certificate
it presented over mutual TLS, so a tampered configuration on one machine cannot widen what
the others accept from it:

- anyone may subscribe, query liveliness and send its own samples out (``egress``);
- the world may publish under ``utsim/<run>/world/**`` and answer the join queryable;
- a medium, a recorder or an agent host may publish only under its own
  ``utsim/<run>/<role>/<name>/**``, declare only its own liveliness token and ask to join
  under its own name only (``utsim/<run>/world/join/<role>/<name>``), so the run's secret
  (utsim.seal) reaches no one but the service it was issued to;
- an agent host may also publish the MAVLink mirror of the vehicles it flies
  (``utsim/<run>/mavlink/<sysid>/*``; every vehicle when the fleet split is not known);
- a MAVLink bridge may publish only frames for the vehicles (``utsim/<run>/mavlink/*/in``);
- a U-space service may also answer queries on its own keys (network Remote ID, constraints),
  which nobody's certificate may ask: in a secured run constraints come from the scenario.
Everything else is denied.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from utsim.errors import UtsimError
from utsim.keys import Keys, check_name

log = logging.getLogger(__name__)

CERT_VALIDITY_DAYS = 365
DEFAULT_PORT = 7447
LOCAL_NAMES = ("localhost", "127.0.0.1")

ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")
READ_MESSAGES = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
WRITE_MESSAGES = ("put", "delete")


class SecurityError(UtsimError):
    """Bad input for the secure configuration (names, certificate authority, addresses)."""


@dataclass(frozen=True)
class Principal:
    """One service of the run: its role, its name (certificate common name and user name)."""

    role: str
    name: str
    address: str = "127.0.0.1"

    @property
    def participant(self) -> str:
        return f"{self.role}/{self.name}"


@dataclass(frozen=True)
class Authority:
    key: ec.EllipticCurvePrivateKey
    cert: x509.Certificate


def new_authority(common_name: str = "utsim run CA") -> Authority:
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CERT_VALIDITY_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False),
                           critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
            .sign(key, hashes.SHA256()))
    return Authority(key, cert)


def load_authority(cert_path: Path, key_path: Path) -> Authority:
    """A certificate authority kept from an earlier run (PEM certificate and private key)."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except (OSError, ValueError) as exc:
        raise SecurityError(f"cannot read the certificate authority {cert_path} / {key_path}: {exc}") from exc
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise SecurityError(f"{key_path}: the certificate authority key must be an elliptic-curve key")
    if cert.public_key().public_numbers() != key.public_key().public_numbers():  # type: ignore[union-attr]
        raise SecurityError(f"{key_path} is not the private key of {cert_path}")
    return Authority(key, cert)


def _alt_names(addresses: Sequence[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for item in dict.fromkeys(addresses):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(item)))
        except ValueError:
            names.append(x509.DNSName(item))
    return names


def issue(authority: Authority, common_name: str, addresses: Sequence[str]
          ) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A certificate for one service, good as TLS server (names `addresses`) and as TLS client."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
            .issuer_name(authority.cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CERT_VALIDITY_DAYS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(_alt_names(addresses)), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(authority.key.public_key()),
                           critical=False)
            .sign(authority.key, hashes.SHA256()))
    return key, cert


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _rule(rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict[str, object]:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": list(key_exprs)}


def own_keys(keys: Keys, principal: Principal, sysids: Sequence[int] | None) -> list[str]:
    """Key expressions `principal` may publish on."""
    if principal.role == "world":
        return [f"{keys.prefix}/world/**"]
    if principal.role == "bridge":
        return [keys.any_mavlink("in")]
    owned = [f"{keys.prefix}/{principal.role}/{principal.name}/**"]
    if principal.role == "agents":
        if sysids is None:
            owned.append(f"{keys.prefix}/mavlink/**")
        else:
            owned += [f"{keys.prefix}/mavlink/{sysid}/*" for sysid in sysids]
    return owned


def access_control(keys: Keys, principals: Sequence[Principal],
                   sysids: Mapping[str, Sequence[int]] | None = None) -> dict[str, object]:
    """The access-control section shared by every service of the run (see the module docstring)."""
    everything = [keys.everything]
    rules = [_rule("read", "ingress", READ_MESSAGES, everything),
             _rule("send", "egress", ALL_MESSAGES, everything)]
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = [{"id": "everyone", "rules": ["read", "send"],
                                          "subjects": [p.name for p in principals]}]
    for p in principals:
        subjects.append({"id": p.name, "cert_common_names": [p.name]})
        mine = own_keys(keys, p, None if sysids is None else sysids.get(p.name, ()))
        rule_ids = [f"{p.name}-publish"]
        rules.append(_rule(f"{p.name}-publish", "ingress", WRITE_MESSAGES, mine))
        if p.role != "bridge":
            rules.append(_rule(f"{p.name}-alive", "ingress", ("liveliness_token", "reply"),
                               [keys.alive(p.role, p.name)]))
            rule_ids.append(f"{p.name}-alive")
        if p.role == "world":
            rules.append(_rule("world-join", "ingress", ("declare_queryable", "reply"), [keys.join]))
            rule_ids.append("world-join")
        else:
            rules.append(_rule(f"{p.name}-join", "ingress", ("query",), [keys.join_as(p.role, p.name)]))
            rule_ids.append(f"{p.name}-join")
        if p.role == "uspace":  # its network Remote ID and constraint queryables, on its own keys
            rules.append(_rule(f"{p.name}-queryables", "ingress", ("declare_queryable", "reply"), mine))
            rule_ids.append(f"{p.name}-queryables")
        policies.append({"id": f"{p.name}-own", "rules": rule_ids, "subjects": [p.name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def fleet_split(uav_ids: Sequence[int], hosts: Sequence[str]) -> dict[str, list[int]]:
    """The MAVLink system ids each host flies when host i of K is started with ``--share i/K``."""
    count = len(hosts)
    return {host: [uid for uid in uav_ids if (uid - 1) % count == index] for index, host in enumerate(hosts)}


def write_run_configs(out_dir: str | Path, run_id: str, hosts: Sequence[str], *,
                      mediums: Sequence[str] = ("medium",), recorders: Sequence[str] = ("recorder",),
                      bridges: Sequence[str] = (), uspaces: Sequence[str] = (), addresses: Mapping[str, str] | None = None,
                      world_endpoint: str | None = None, authority: Authority | None = None,
                      sysids: Mapping[str, Sequence[int]] | None = None, access: bool = True) -> dict[str, Path]:
    """Write certificates, the user dictionary and one zenoh JSON5 file per service; returns name -> file.

    `addresses` maps a service name to the address it listens on (default 127.0.0.1); each
    certificate names its service's address and localhost. `world_endpoint` (default
    tls/<world address>:7447) is where the world listens and the others connect.
    """
    keys = Keys(run_id)
    addresses = dict(addresses or {})
    principals = [Principal("world", "world", addresses.get("world", "127.0.0.1"))]
    for role, names in (("medium", mediums), ("recorder", recorders), ("agents", hosts), ("bridge", bridges),
                        ("uspace", uspaces)):
        for name in names:
            check_name(f"{role} name", name)
            principals.append(Principal(role, name, addresses.get(name, "127.0.0.1")))
    seen = [p.name for p in principals]
    if len(set(seen)) != len(seen):
        raise SecurityError(f"service names must be unique across roles, got {seen}")
    unknown = set(addresses) - set(seen)
    if unknown:
        raise SecurityError(f"addresses given for services that are not in the run: {sorted(unknown)}")
    world_endpoint = world_endpoint or f"tls/{principals[0].address}:{DEFAULT_PORT}"
    if not world_endpoint.startswith("tls/"):
        raise SecurityError(f"the world endpoint must be a tls/HOST:PORT endpoint, got {world_endpoint!r}")

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        authority = authority or new_authority(f"utsim {run_id} CA")
        ca_cert = _cert_pem(authority.cert)
        (out / "ca.pem").write_bytes(ca_cert)
        _write_secret(out / "ca-key.pem", _key_pem(authority.key))
        acl = access_control(keys, principals, sysids) if access else {"enabled": False}
        written: dict[str, Path] = {}
        for p in principals:
            own = out / p.name
            own.mkdir(exist_ok=True)
            ca_path = own / "ca.pem"
            ca_path.write_bytes(ca_cert)
            key, cert = issue(authority, p.name, [p.address, *LOCAL_NAMES])
            cert_path, key_path = own / f"{p.name}.pem", own / f"{p.name}-key.pem"
            cert_path.write_bytes(_cert_pem(cert))
            _write_secret(key_path, _key_pem(key))
            config = service_config(p, world_endpoint, ca_path, cert_path, key_path, acl)
            path = own / f"{p.name}.json5"
            _write_secret(path, (json.dumps(config, indent=2) + "\n").encode())
            written[p.name] = path
    except OSError as exc:
        raise SecurityError(f"cannot write the secure configuration into {out}: {exc}") from exc
    log.info("wrote zenoh configurations for run %s into %s: %s", run_id, out, ", ".join(written))
    return written


def service_config(principal: Principal, world_endpoint: str, ca: Path, cert: Path, key: Path,
                   acl: Mapping[str, object]) -> dict[str, object]:
    """One service's zenoh configuration: peer mode, TLS endpoints, mutual TLS with its certificate, ACL."""
    if principal.role == "world":
        listen, connect = [world_endpoint], []
    else:
        listen, connect = [f"tls/{_host(principal.address)}:0"], [world_endpoint]
    tls = {"root_ca_certificate": str(ca.resolve()), "enable_mtls": True, "verify_name_on_connect": True,
           "listen_certificate": str(cert.resolve()), "listen_private_key": str(key.resolve()),
           "connect_certificate": str(cert.resolve()), "connect_private_key": str(key.resolve())}
    return {
        "mode": "peer",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls}},
        "access_control": dict(acl),
    }


def _host(address: str) -> str:
    try:
        return f"[{address}]" if ipaddress.ip_address(address).version == 6 else address
    except ValueError:
        return address


def _write_secret(path: Path, data: bytes) -> None:
    """Write a file only its owner can read, from the start (not chmod after the fact)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as stream:
        os.fchmod(stream.fileno(), 0o600)  # an existing file keeps its mode through O_CREAT
        stream.write(data)
