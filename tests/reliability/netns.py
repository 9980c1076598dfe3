"""Two hosts on one machine: two network namespaces joined by a veth pair (ros-env.md, "Two hosts").

Addresses on a private /24 that exists only inside the namespaces; nothing is routed out of them.
:func:`two_hosts` removes every namespace (and with it the veth) also when the body fails.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess

SUBNET = "10.217.77"


def _run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True, check=check, timeout=20)


def why_not() -> str | None:
    """The reason two namespaces with nftables loss cannot be made here (None: they can)."""
    if os.geteuid() != 0:
        return "not root: network namespaces need CAP_SYS_ADMIN"
    for tool in ("ip", "nft"):
        if shutil.which(tool) is None:
            return f"'{tool}' is not installed (apt-get install -y {'iproute2' if tool == 'ip' else 'nftables'})"
    probe = f"jamprobe{os.getpid()}"
    r = _run("ip", "netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"ip netns add failed: {r.stderr.strip()}"
    try:
        r = _run("ip", "netns", "exec", probe, "nft", "add", "table", "inet", "probe", check=False)
        if r.returncode != 0:
            return f"nft inside a namespace failed: {r.stderr.strip()}"
    finally:
        _run("ip", "netns", "del", probe, check=False)
    return None


class Hosts:
    def __init__(self, tag: str):
        self.a, self.b = f"jamA{tag}", f"jamB{tag}"         # a: the driver's host; b: planner and model
        self.va, self.vb = f"vja{tag}"[:15], f"vjb{tag}"[:15]
        self.addr_a, self.addr_b = f"{SUBNET}.1", f"{SUBNET}.2"

    def exec_argv(self, ns: str, argv: list) -> list:
        return ["ip", "netns", "exec", ns, *argv]

    def loss(self, percent_mod: int | None) -> None:
        """Drop 1 in ``percent_mod`` UDP packets on input in both namespaces (None: remove the rule)."""
        for ns in (self.a, self.b):
            _run("ip", "netns", "exec", ns, "nft", "delete", "table", "inet", "loss", check=False)
            if percent_mod:
                _run("ip", "netns", "exec", ns, "nft", "add", "table", "inet", "loss")
                _run("ip", "netns", "exec", ns, "nft", "add", "chain", "inet", "loss", "in",
                     "{ type filter hook input priority 0; }")
                _run("ip", "netns", "exec", ns, "nft", "add", "rule", "inet", "loss", "in", "meta", "l4proto", "udp",
                     "numgen", "random", "mod", str(percent_mod), "0", "drop")

    def link(self, up: bool) -> None:
        _run("ip", "netns", "exec", self.a, "ip", "link", "set", self.va, "up" if up else "down")


@contextlib.contextmanager
def two_hosts(tag: str):
    h = Hosts(tag)
    try:
        _run("ip", "netns", "add", h.a)
        _run("ip", "netns", "add", h.b)
        _run("ip", "link", "add", h.va, "netns", h.a, "type", "veth", "peer", "name", h.vb, "netns", h.b)
        for ns, dev, addr in ((h.a, h.va, h.addr_a), (h.b, h.vb, h.addr_b)):
            _run("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
            _run("ip", "netns", "exec", ns, "ip", "addr", "add", f"{addr}/24", "dev", dev)
            _run("ip", "netns", "exec", ns, "ip", "link", "set", dev, "up", "multicast", "on")
            # No default route in a namespace: DDS discovery's multicast needs a route of its own on the link
            _run("ip", "netns", "exec", ns, "ip", "route", "add", "224.0.0.0/4", "dev", dev, check=False)
        yield h
    finally:
        for ns in (h.a, h.b):
            _run("ip", "netns", "del", ns, check=False)     # removes the veth pair with it
