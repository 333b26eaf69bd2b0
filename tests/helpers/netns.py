"""Test hosts in network namespaces, made and removed by the test: two on one veth pair, or several on a bridge."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


def _sysctl(namespace: str, sysctls: dict[str, str] | None) -> None:
    for name, value in (sysctls or {}).items():
        subprocess.run(["ip", "netns", "exec", namespace, "sysctl", "-qw", f"{name}={value}"],
                       check=True, capture_output=True, timeout=30)


CUT_TOLERANT_TCP = {"net.ipv4.tcp_rto_max_ms": "1000", "net.ipv4.tcp_retries2": "120"}
"""TCP as the README asks of machines whose links may be cut: a retransmission at least every second (a link
back carries traffic again within a second), and 120 of them (about two minutes) before TCP gives a
connection up (zenoh's lease, the timeout plus 5 s, closes a link first)."""


@dataclass(frozen=True)
class Host:
    namespace: str
    address: str

    def command(self, argv: list[str]) -> list[str]:
        """`argv` run inside this host's namespace."""
        return ["ip", "netns", "exec", self.namespace, *argv]

    def endpoint(self, port: int) -> str:
        return f"tcp/{self.address}:{port}"


@contextmanager
def two_hosts(tag: str, subnet: str = "10.231.7",
              sysctls: dict[str, str] | None = None) -> Iterator[tuple[Host, Host]]:
    """Namespaces `<tag>-a` (subnet.1) and `<tag>-b` (subnet.2) on one veth link; both removed afterwards.
    `sysctls` are set in both (e.g. CUT_TOLERANT_TCP)."""
    suffix = f"{os.getpid() % 100000}"
    names = (f"{tag}a{suffix}", f"{tag}b{suffix}")
    veth = (f"va{suffix}", f"vb{suffix}")
    hosts = (Host(names[0], f"{subnet}.1"), Host(names[1], f"{subnet}.2"))
    try:
        for ns in names:
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _sysctl(ns, sysctls)
        _ip("link", "add", veth[0], "netns", names[0], "type", "veth", "peer", "name", veth[1], "netns", names[1])
        for host, dev in zip(hosts, veth):
            _ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev", dev)
            _ip("-n", host.namespace, "link", "set", dev, "up")
        yield hosts
    finally:
        for ns in names:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


@contextmanager
def hosts_on_bridge(tag: str, count: int, subnet: str = "10.231.9",
                    sysctls: dict[str, str] | None = None) -> Iterator[tuple[Host, ...]]:
    """`count` namespaces (subnet.1, .2, ...) each linked by veth to one bridge in a switch namespace of its own;
    `sysctls` are set in each host (e.g. CUT_TOLERANT_TCP)."""
    suffix = f"{os.getpid() % 100000}"
    switch = f"{tag}s{suffix}"
    names = [f"{tag}{i}{suffix}" for i in range(count)]
    hosts = tuple(Host(ns, f"{subnet}.{i + 1}") for i, ns in enumerate(names))
    try:
        for ns in (switch, *names):
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for ns in names:
            _sysctl(ns, sysctls)
        _ip("-n", switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", switch, "link", "set", "br0", "up")
        for i, host in enumerate(hosts):
            port, dev = f"p{i}{suffix}", f"h{i}{suffix}"
            _ip("link", "add", port, "netns", switch, "type", "veth", "peer", "name", dev, "netns", host.namespace)
            _ip("-n", switch, "link", "set", port, "master", "br0")
            _ip("-n", switch, "link", "set", port, "up")
            _ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev", dev)
            _ip("-n", host.namespace, "link", "set", dev, "up")
        yield hosts
    finally:
        for ns in (*names, switch):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def link(host: Host, up: bool) -> None:
    """Bring the host's end of the veth link down (cut) or up again."""
    devices = subprocess.run(["ip", "-n", host.namespace, "-o", "link", "show", "type", "veth"],
                             capture_output=True, text=True, check=True, timeout=30).stdout
    dev = devices.split(":")[1].strip().split("@")[0]
    _ip("-n", host.namespace, "link", "set", dev, "up" if up else "down")


def unavailable() -> str | None:
    """Why this machine cannot make network namespaces (not root, no `ip`, forbidden), or None when it can."""
    probe = f"utprobe{os.getpid() % 100000}"
    try:
        made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"cannot run `ip netns`: {exc}"
    if made.returncode != 0:
        return f"network namespaces are not allowed here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True, timeout=30)
    return None
