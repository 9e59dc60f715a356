"""What a launch starts: the process list for a router, a mainframe, qnet and N qubots."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

from qubot_fleet.ops.launcher import Start
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ros2.flags import ros2_arguments
from qubot_fleet.ros2.graph import Ros2Options
from qubot_fleet.world.grid import World


@dataclass
class FleetPlan:
    fleet: str = "default"
    qubots: int = 4
    world: str = "rooms_with_corridor"
    rate: float = 10.0
    endpoint: str = "tcp/127.0.0.1:7447"
    db: Path | None = None
    record: Path | None = None
    qnet: bool = True
    qnet_args: list[str] = field(default_factory=list)  # e.g. ["--loss", "0.1", "--eavesdrop", "q01,q02"]
    seed: int = 0
    anomalies: int = 0
    site_seed: int = 0
    extra_mainframe: list[str] = field(default_factory=list)
    qubot_ids: list[str] | None = None
    starts: dict[str, tuple[int, int]] = field(default_factory=dict)
    # Qubots as zenoh clients of the router, not peers: with peers every qubot links to
    # every other (64 qubots: ~2000 links), which `bench fleet` measured at 80 MB RSS per
    # qubot, 1 core for the qubots, lost first states and seconds of p99 latency; as
    # clients: 66 MB, 0.3 cores, none lost, p99 60 ms (docs/performance.md). None: peer.
    qubot_mode: str | None = "client"
    foxglove: str | None = None  # `mainframe --foxglove HOST:PORT`: the live view; None: off
    notes: list[str] = field(default_factory=list)  # one line each, for the user (e.g. a port taken)
    noise: str = ""  # `qubot --noise SPEC` for every qubot (quantum.noise syntax); "" leaves it off
    # the fleet's pre-shared QKD secrets (contract.qkd_secrets), given to every qubot; the
    # launch/demo write a fresh one into the run folder (ops.local_fleet.plan_from_args)
    qkd_secret: Path | None = None
    layout: str | None = None  # where the launch wrote this fleet's Foxglove layout (a line for the user)
    ros2: Ros2Options | None = None  # `--ros2 ...` for the mainframe and every qubot; None: off
    # Added to the launcher's niceness for every qubot: with hundreds of qubots on a few
    # cores the router, mainframe and recorder, which every qubot depends on, go first.
    qubot_nice: int = 5
    start: Start = "zygote"  # how the qubots start: forked by a zygote, or spawned (`ops.launcher`)


def has_command(module: str) -> bool:
    """Whether a subcommand module exists (qnet arrives with its own issue)."""
    return importlib.util.find_spec(f"qubot_fleet.cli.commands.{module}") is not None


def spread_starts(world: World, n: int) -> list[tuple[int, int]]:
    """Start cells: the world's start first, then free cells evenly spread over the map
    (distinct while there are enough free cells)."""
    free = [c for c in world.free_cells() if c not in (world.start, world.goal)]
    others = [free[(i * len(free)) // max(n - 1, 1) % len(free)] for i in range(n - 1)]
    return [world.start, *others][:n]


def qubot_ids(n: int) -> list[str]:
    width = max(2, len(str(n)))
    return [f"q{i:0{width}d}" for i in range(1, n + 1)]


# The node processes, each run as `python -m <module> <flags>` (nodes/<x>.py's own main):
# booting one never goes through the command tree.
NODE_MODULES = {
    "router": "qubot_fleet.nodes.router",
    "mainframe": "qubot_fleet.nodes.mainframe",
    "qnet": "qubot_fleet.nodes.qnet",
    "qubot": "qubot_fleet.nodes.qubot",
}


def router_spec(*listen: str, connect: tuple[str, ...] = ()) -> ProcessSpec:
    """A router listening on these endpoints (and linked to others): every process of a
    fleet connects to it, so it is critical and started first."""
    args = [*(a for ep in listen for a in ("-l", ep)), *(a for ep in connect for a in ("-e", ep))]
    return ProcessSpec("router", args, ready="router ready", critical=True, module=NODE_MODULES["router"])


def qnet_spec(fleet: str, qnet_args: list[str], endpoint: str) -> ProcessSpec:
    """The quantum-network process of a fleet (noise and eavesdropper flags in `qnet_args`)."""
    args = ["--fleet", fleet, *qnet_args, "-e", endpoint]
    return ProcessSpec("qnet", args, ready="qnet ready", module=NODE_MODULES["qnet"])


def plan_processes(plan: FleetPlan, world: World) -> list[ProcessSpec]:
    mesh = ["-e", plan.endpoint]
    specs = [router_spec(plan.endpoint)]
    mainframe = ["--fleet", plan.fleet, *mesh]
    if plan.db is not None:
        mainframe += ["--db", str(plan.db)]
    mainframe += ["--map", plan.world]  # drawn in the recording, and the traffic schedule's floor
    if plan.record is not None:
        mainframe += ["--record", str(plan.record)]
    if plan.foxglove is not None:
        mainframe += ["--foxglove", plan.foxglove]
    ros2 = ros2_arguments(plan.ros2)
    mainframe += ros2
    mainframe += plan.extra_mainframe
    specs.append(
        ProcessSpec("mainframe", mainframe, ready="mainframe ready", critical=True, module=NODE_MODULES["mainframe"])
    )
    if plan.qnet and has_command("qnet"):
        specs.append(qnet_spec(plan.fleet, plan.qnet_args, plan.endpoint))
    ids = plan.qubot_ids or qubot_ids(plan.qubots)
    default_starts = spread_starts(world, len(ids))
    for i, qid in enumerate(ids):
        r, c = plan.starts.get(qid, default_starts[i])
        args = [
            "--id",
            qid,
            "--fleet",
            plan.fleet,
            "--map",
            plan.world,
            "--start",
            f"{r},{c}",
            "--rate",
            f"{plan.rate:g}",
            "--seed",
            str(plan.seed + i + 1),
            "--anomalies",
            str(plan.anomalies),
            "--site-seed",
            str(plan.site_seed),
            *mesh,
        ]
        if plan.qubot_mode:
            args += ["-m", plan.qubot_mode]
        if plan.noise:
            args += ["--noise", plan.noise]
        if plan.qkd_secret is not None:
            args += ["--qkd-secret", str(plan.qkd_secret)]
        if plan.db is not None:  # beside the ledger: a restarted qubot resumes where it stood
            args += ["--position-file", str(Path(plan.db).parent / f"{qid}.position.json")]
        args += ros2
        specs.append(
            ProcessSpec(
                qid, args, ready=f"qubot {qid} ready", module=NODE_MODULES["qubot"], nice=plan.qubot_nice, fork=True
            )
        )
    return specs
