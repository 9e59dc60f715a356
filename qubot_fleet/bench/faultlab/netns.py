"""Hosts on one machine: Linux network namespaces joined by veth links to one switch.

Why: a multi-host fleet (one zenoh router per host, routers linked to each other) can
be run and broken for real on one machine. Each host is a namespace with its own
loopback and one link `eth0` (10.20.0.<i+1>/24) to a bridge that lives in a namespace
of its own, so the machine's own interfaces are never touched. A partition is the
switch side of a host's link set down; link quality is `tc netem` on each host's
`eth0`. Everything made is deleted when the block ends, however it ends.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from types import TracebackType

SUBNET = "10.20.0"


class NetnsError(RuntimeError):
    """A namespace command failed (its one-line error says which and why)."""


def unavailable() -> str | None:
    """Why namespaces cannot be used here (one line), or None when they can."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    probe = f"qfprobe{os.getpid() % 100000}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip() or made.returncode}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _run(*argv: str) -> None:
    done = subprocess.run(list(argv), capture_output=True, text=True)
    if done.returncode != 0:
        raise NetnsError(f"{' '.join(argv)}: {done.stderr.strip() or f'exit {done.returncode}'}")


class Hosts:
    """`n` hosts as namespaces `qf<tag>h<i>` on a bridge in `qf<tag>sw`; a context manager."""

    def __init__(self, n: int, tag: str | None = None) -> None:
        self.n = n
        self.tag = tag or str(os.getpid() % 100000)
        self.switch = f"qf{self.tag}sw"
        self._made: list[str] = []
        self.cut: set[int] = set()

    def ns(self, i: int) -> str:
        return f"qf{self.tag}h{i}"

    def addr(self, i: int) -> str:
        return f"{SUBNET}.{i + 1}"

    def prefix(self, i: int) -> list[str]:
        """Run a command on host i: `ip netns exec` (which keeps the environment)."""
        return ["ip", "netns", "exec", self.ns(i)]

    def _port(self, i: int) -> str:
        return f"qf{self.tag}p{i}"

    def __enter__(self) -> Hosts:
        try:
            self._add_ns(self.switch)
            _run("ip", "-n", self.switch, "link", "add", "br0", "type", "bridge")
            _run("ip", "-n", self.switch, "link", "set", "br0", "up")
            for i in range(self.n):
                ns, port = self.ns(i), self._port(i)
                self._add_ns(ns)
                _run("ip", "link", "add", port, "type", "veth", "peer", "name", f"qf{self.tag}e{i}")
                _run("ip", "link", "set", f"qf{self.tag}e{i}", "netns", ns)
                _run("ip", "link", "set", port, "netns", self.switch)
                _run("ip", "-n", ns, "link", "set", f"qf{self.tag}e{i}", "name", "eth0")
                _run("ip", "-n", ns, "addr", "add", f"{self.addr(i)}/24", "dev", "eth0")
                _run("ip", "-n", ns, "link", "set", "eth0", "up")
                _run("ip", "-n", ns, "link", "set", "lo", "up")
                _run("ip", "-n", self.switch, "link", "set", port, "master", "br0")
                _run("ip", "-n", self.switch, "link", "set", port, "up")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, _t: type[BaseException] | None, _e: BaseException | None, _tb: TracebackType | None) -> None:
        self.close()

    def _add_ns(self, name: str) -> None:
        _run("ip", "netns", "add", name)
        self._made.append(name)

    def close(self) -> None:
        """Delete every namespace made (their veth ends go with them)."""
        for name in reversed(self._made):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        self._made.clear()

    def partition(self, i: int) -> None:
        """Cut host i off the switch (its own loopback, router and qubots keep running)."""
        _run("ip", "-n", self.switch, "link", "set", self._port(i), "down")
        self.cut.add(i)

    def heal(self, i: int) -> None:
        _run("ip", "-n", self.switch, "link", "set", self._port(i), "up")
        self.cut.discard(i)

    def heal_all(self) -> None:
        for i in sorted(self.cut):
            self.heal(i)

    def netem(self, spec: str) -> None:
        """Apply `tc qdisc ... netem <spec>` (e.g. "delay 20ms loss 1%") to every host's link."""
        for i in range(self.n):
            _run("ip", "netns", "exec", self.ns(i), "tc", "qdisc", "add", "dev", "eth0", "root", "netem", *spec.split())
