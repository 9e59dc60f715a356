"""The multi-host fleet `bench mesh` measures: hosts, routers, shapers, mainframe, qubots.

Hosts are network namespaces on this machine (`bench.faultlab.netns.Hosts`): each runs its own
`qubot-fleet router` (listening on its loopback and its link address, dialling every
lower-numbered host's router), and its qubots as clients of that router on loopback.
The mainframe (ledger, recording) is on host 0. The bench process is a client of host
0's router through a unix socket (a path is not bound to a network namespace), as a CLI
on host 0 would be.

Links are clean, or slowed by `tc netem` where the kernel has it, or shaped in user
space (`bench.faultlab.shaper`): then host i's router dials, for each j < i, a shaper on its own
loopback that relays to host j's router across the link, so every router-to-router
byte is delayed in both directions while a partition (the switch port down) still cuts
the real link under it.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qubot_fleet.bench.faultlab.netns import Hosts
from qubot_fleet.bench.faultlab.shaping import Shaping
from qubot_fleet.bench.fleet_runner import bench_plan
from qubot_fleet.contract.messages import AWARDED_STATES
from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes, router_spec
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import Supervisor

PORT = 7447  # every host's router port (each namespace has its own)
SHAPER_PORT = 7500  # + j: on host i's loopback, the shaped way to host j's router


class Watch:
    """TaskRecords as they arrive (stamped on the zenoh thread, decoded here)."""

    def __init__(self) -> None:
        self.q: queue.SimpleQueue[tuple[int, bytes]] = queue.SimpleQueue()
        self.latest: dict[str, Any] = {}
        self.first_assigned: dict[str, tuple[int, str]] = {}
        self.seen: list[tuple[int, Any]] = []

    def put(self, sample: Any) -> None:
        self.q.put((time.time_ns(), sample.payload.to_bytes()))

    def drain(self, timeout: float) -> None:
        from qubot_fleet.contract import messages as m
        from qubot_fleet.contract.codec import DecodeError, decode

        try:
            ns, raw = self.q.get(timeout=timeout)
        except queue.Empty:
            return
        while True:
            try:
                rec = decode(raw, m.TaskRecord)
            except DecodeError:
                rec = None
            if rec is not None:
                self.latest[rec.task_id] = rec
                self.seen.append((ns, rec))
                if rec.state in AWARDED_STATES and rec.task_id not in self.first_assigned and rec.qubot:
                    self.first_assigned[rec.task_id] = (ns, rec.qubot)
            try:
                ns, raw = self.q.get_nowait()
            except queue.Empty:
                return

    def until(self, pred: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                return False
            self.drain(0.05)
        return True


@dataclass
class MeshFleet:
    """A running multi-host fleet: the hosts, the supervised processes, who runs where."""

    net: Hosts
    sup: Supervisor
    host_of: dict[str, int]  # qubot id -> host
    keys: Any
    tag: str
    plan: FleetPlan
    sock: Path  # host 0's router on a unix socket: how this process joins as a client
    shapers: list[str] = field(default_factory=list)  # supervised names, one per host that dials

    def client(self) -> Any:
        from qubot_fleet.mesh.session import MeshOptions

        return MeshOptions(mode="client", connect=[f"unixsock-stream/{self.sock}"])


def shaper_spec(net: Hosts, i: int, shaping: Shaping, seed: int) -> ProcessSpec:
    """Host i's shaper: one route per lower-numbered host j, loopback -> j's router over the link."""
    routes = [a for j in range(i) for a in ("--route", f"127.0.0.1:{SHAPER_PORT + j}={net.addr(j)}:{PORT}")]
    args = [*routes, *shaping.args(), "--seed", str(1000 * seed + i)]
    return ProcessSpec(
        f"shaper-h{i}", args, ready="shaper ready", module="qubot_fleet.bench.faultlab.shaper", prefix=net.prefix(i)
    )


@contextmanager
def mesh_fleet(
    hosts: int,
    qubots_per_host: int,
    run_dir: Path,
    rate: float = 10.0,
    netem: str | None = None,
    seed: int = 0,
    world_name: str = "rooms_with_corridor",
    ready_timeout: float = 300.0,
    say: Callable[[str], None] = lambda _t: None,
    shaping: Shaping | None = None,
) -> Iterator[MeshFleet]:
    """Hosts as namespaces, a router on each (host i dials every host j < i, through its
    shaper when `shaping`), the mainframe (ledger, recording) on host 0, `qubots_per_host`
    qubots per host as clients of their router. Stopped (qubots, mainframe, routers,
    shapers) and the namespaces deleted when the block ends."""
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.world.grid import load_world

    world = load_world(world_name)
    fleet = "mesh"
    run_dir.mkdir(parents=True, exist_ok=True)
    sock = run_dir / "h0.sock"
    tag = f"{time.time_ns() // 1_000_000 % 100000}"
    local = f"tcp/127.0.0.1:{PORT}"
    # a qubot runs in its host's network namespace (a prefix): spawned, never forked
    plan = bench_plan(
        "mesh",
        hosts * qubots_per_host,
        run_dir,
        world_name,
        "client",
        tag,
        fleet=fleet,
        endpoint=local,
        rate=rate,
        seed=seed,
        start="spawn",
    )
    host_of: dict[str, int] = {}
    shapers: list[str] = []
    with Hosts(hosts, tag=tag) as net, Supervisor(log_dir=run_dir / "logs") as sup:
        say(f"{hosts} hosts up (namespaces {net.ns(0)}..{net.ns(hosts - 1)})")
        if netem:
            net.netem(netem)
        for i in range(hosts):
            listen = [local, f"tcp/{net.addr(i)}:{PORT}"] + ([f"unixsock-stream/{sock}"] if i == 0 else [])
            if shaping is not None and i > 0:
                shapers.append(sup.spawn(shaper_spec(net, i, shaping, seed), ready_timeout=30).name)
                dial = tuple(f"tcp/127.0.0.1:{SHAPER_PORT + j}" for j in range(i))
            else:
                dial = tuple(f"tcp/{net.addr(j)}:{PORT}" for j in range(i))
            spec = router_spec(*listen, connect=dial)
            spec.name, spec.prefix = f"router-h{i}", net.prefix(i)
            sup.spawn(spec, ready_timeout=30)
        specs = [s for s in plan_processes(plan, world) if s.name != "router"]
        qubot_specs = [s for s in specs if s.name != "mainframe"]
        for k, spec in enumerate(qubot_specs):
            host_of[spec.name] = k // qubots_per_host
            spec.prefix = net.prefix(host_of[spec.name])
        mainframe = next(s for s in specs if s.name == "mainframe")
        mainframe.prefix = net.prefix(0)
        sup.spawn(mainframe, ready_timeout=60)
        say(f"starting {len(qubot_specs)} qubots, {qubots_per_host} per host")
        for spec in qubot_specs:
            sup.add(spec)
        sup.start_all_then_wait([s.name for s in qubot_specs], ready_timeout=ready_timeout)
        try:
            yield MeshFleet(net, sup, host_of, Keys(fleet), tag, plan, sock, shapers)
        finally:
            say("stopping the fleet")
            net.heal_all()
            sup.stop(order=list(host_of))
            sup.stop(order=["mainframe"])
            sup.stop()
