"""A fleet on this machine from the flags `launch` and `demo` share.

Why here and not in a command: both commands start the same fleet, so the flags, their
checks and the plan they make are written once. Bad flags raise `PlanError`, one line.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from qubot_fleet.ops.fleet_plan import NODE_MODULES, FleetPlan, plan_processes
from qubot_fleet.ops.launcher import STARTS, Fleet
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import free_port, port_in_use


class PlanError(ValueError):
    """A flag or a manifest that makes no fleet: one line for the user."""


FOXGLOVE_PORT = 8765


def foxglove_address(text: str) -> tuple[str | None, str | None]:
    """(the address to serve on or None, a note for the user or None). A taken port is
    no reason to refuse a fleet: the next free port is used, and the user told."""
    if text == "off":
        return None, None
    host, _, port = text.rpartition(":")
    host = host or "127.0.0.1"
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise PlanError(f"--foxglove wants [HOST:]PORT or off, not {text!r}")
    wanted = int(port)
    for candidate in range(wanted, min(wanted + 20, 65536)):
        if not port_in_use(candidate, host):
            note = None if candidate == wanted else f"port {wanted} is taken: the Foxglove live view uses {candidate}"
            return f"{host}:{candidate}", note
    return None, f"ports {wanted}-{wanted + 19} are taken: no Foxglove live view"


def default_foxglove_address() -> tuple[tuple[str, int], str | None]:
    """127.0.0.1:8765, or the next free port after it (with a note saying so); PlanError when none is."""
    chosen, note = foxglove_address(f"127.0.0.1:{FOXGLOVE_PORT}")
    if chosen is None:
        raise PlanError(note or "no free port for a Foxglove server")
    host, _, port = chosen.rpartition(":")
    return (host, int(port)), note


def add_fleet_arguments(parser: argparse.ArgumentParser, qubots: int = 4) -> None:
    """Flags shared by `launch` and `demo`."""
    parser.add_argument("--qubots", type=int, default=qubots, help=f"number of qubot processes (default {qubots})")
    parser.add_argument("--map", default="rooms_with_corridor", help="shipped world name or map file")
    parser.add_argument("--fleet", default="default", help="fleet name (default: default)")
    parser.add_argument("--rate", type=float, default=10.0, help="qubot state rate in Hz (default 10)")
    parser.add_argument("--run-dir", default=None, help="folder for logs, ledger and recording (default runs/<time>)")
    parser.add_argument("--record", default=None, help="MCAP recording (default <run-dir>/fleet.mcap)")
    parser.add_argument("--db", default=None, help="SQLite ledger (default <run-dir>/fleet.db)")
    parser.add_argument(
        "--port", type=int, default=7447, help="router port on 127.0.0.1 (0: any free port; default 7447)"
    )
    parser.add_argument(
        "--foxglove",
        default=f"127.0.0.1:{FOXGLOVE_PORT}",
        metavar="[HOST:]PORT",
        help=f"the mainframe's live view for Foxglove (default 127.0.0.1:{FOXGLOVE_PORT}; 'off' for none)",
    )
    parser.add_argument("--seed", type=int, default=0, help="base seed; qubot i gets seed+i")
    parser.add_argument("--anomalies", type=int, default=0, help="dipole anomalies planted in the site's field")
    parser.add_argument("--site-seed", type=int, default=0, help="seed of the planted anomalies (one site, all qubots)")
    parser.add_argument("--no-qnet", action="store_true", help="do not start the quantum-network process")
    parser.add_argument("--loss", type=float, default=None, metavar="P", help="qnet: qubit loss probability")
    parser.add_argument("--depolarize", type=float, default=None, metavar="P", help="qnet: depolarizing probability")
    parser.add_argument("--eavesdrop", default=None, metavar="FROM,TO", help="qnet: intercept-resend on this link")
    parser.add_argument("--manifest", default=None, help="fleet manifest file (deploy/fleet.example.toml)")
    parser.add_argument(
        "--noise", default=None, metavar="SPEC", help="per-QCU noise of every qubot, e.g. depolarizing=0.01,t1=50e-6"
    )
    defaults = FleetPlan()
    parser.add_argument(
        "--start",
        choices=STARTS,
        default=defaults.start,
        help=f"how qubots start: forked by a zygote that imported the stack once (shared memory, seconds"
        f" for many), or each spawned as a fresh interpreter (default {defaults.start})",
    )
    parser.add_argument(
        "--qubot-nice",
        type=int,
        default=defaults.qubot_nice,
        metavar="N",
        help=f"qubots run N nicer than the router, mainframe and qnet, which they depend on"
        f" (0-19, default {defaults.qubot_nice})",
    )
    from qubot_fleet.ros2.flags import add_ros2_arguments

    add_ros2_arguments(parser, "every qubot (pose, readings, diagnostics) and the mainframe's map and fleet")


def plan_from_args(args: argparse.Namespace) -> tuple[FleetPlan, list[ProcessSpec], Path]:
    """Check the flags and build the process list: (plan, specs, run folder)."""
    from qubot_fleet.world.grid import MapError, load_world

    if args.qubots < 0 or args.qubots > 256:
        raise PlanError(f"--qubots must be between 0 and 256, not {args.qubots}")
    qnet_args: list[str] = []
    for flag, value in (("--loss", args.loss), ("--depolarize", args.depolarize)):
        if value is not None:
            if not 0.0 <= value <= 1.0:
                raise PlanError(f"{flag} must be a probability in [0, 1], not {value:g}")
            qnet_args += [flag, f"{value:g}"]
    from qubot_fleet.contract.keys import BadKey, check_id, check_link

    try:  # checked here, before anything starts, not by a child that dies of it
        check_id(args.fleet, "fleet name (--fleet)")
        if args.eavesdrop is not None:
            qnet_args += ["--eavesdrop", ",".join(check_link(args.eavesdrop))]
    except BadKey as exc:
        raise PlanError(str(exc)) from None
    if not 0 <= args.port <= 65535:
        raise PlanError(f"--port must be in 0..65535, not {args.port}")
    if args.anomalies < 0 or args.seed < 0 or args.site_seed < 0:
        raise PlanError("--anomalies, --seed and --site-seed must be >= 0")
    if getattr(args, "max_restarts", 0) < 0:
        raise PlanError(f"--max-restarts must be >= 0, not {args.max_restarts}")
    noise = ""
    if args.noise is not None:
        from qubot_fleet.quantum.noise import parse_noise

        try:
            noise = parse_noise(args.noise).spec()
        except ValueError as exc:
            raise PlanError(str(exc)) from None
    from qubot_fleet.ros2.flags import ros2_options
    from qubot_fleet.ros2.messages import missing

    try:
        domain = ros2_options(args)
    except ValueError as exc:
        raise PlanError(str(exc)) from None
    if domain is not None and (reason := missing()) is not None:
        raise PlanError(f"--ros2: {reason}")
    if not 0 <= args.qubot_nice <= 19:
        raise PlanError(f"--qubot-nice must be in 0..19, not {args.qubot_nice}")
    if args.rate <= 0 or args.rate > 1000:
        raise PlanError(f"--rate must be in (0, 1000] Hz, not {args.rate:g}")
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
    port = args.port or free_port()
    if port_in_use(port):
        raise PlanError(f"port {port} on 127.0.0.1 is in use (another fleet?); pass --port 0 for a free one")
    plan = FleetPlan(
        fleet=args.fleet,
        qubots=args.qubots,
        world=args.map,
        rate=args.rate,
        endpoint=f"tcp/127.0.0.1:{port}",
        db=Path(args.db) if args.db else run_dir / "fleet.db",
        record=Path(args.record) if args.record else run_dir / "fleet.mcap",
        qnet=not args.no_qnet,
        seed=args.seed,
        anomalies=args.anomalies,
        site_seed=args.site_seed,
        qnet_args=qnet_args,
        noise="" if noise == "none" else noise,
        ros2=domain,
        qubot_nice=args.qubot_nice,
        start=args.start,
    )
    plan.foxglove, note = foxglove_address(args.foxglove)
    if note:
        plan.notes.append(note)
    if args.manifest:
        from qubot_fleet.deployment.manifest import apply_manifest

        try:
            plan = apply_manifest(plan, args.manifest)
        except (OSError, ValueError) as exc:
            raise PlanError(f"bad manifest {args.manifest}: {exc}") from None
    try:
        world = load_world(plan.world)  # after the manifest, which may name another world
    except (MapError, OSError, ValueError) as exc:
        raise PlanError(f"cannot load map {plan.world!r}: {exc}") from None
    if plan.qnet and plan.qkd_secret is None:  # qkd authenticates its first run with these
        from qubot_fleet.ops.lab import write_qkd_secrets

        run_dir.mkdir(parents=True, exist_ok=True)
        plan.qkd_secret = write_qkd_secrets(run_dir / "qkd-secrets.json", qubot_names(plan_processes(plan, world)))
    return plan, plan_processes(plan, world), run_dir


def new_run_dir(run_dir: Path) -> Path | None:
    """The outermost folder of `run_dir` that does not exist yet (what this launch will
    make, e.g. `runs/` and `runs/<time>/`), or None when the run folder is there already:
    only what a launch made may a failed start take away again."""
    top = None
    for folder in (run_dir, *run_dir.parents):
        if folder.exists():
            break
        top = folder
    return top


def remove_failed_run(run_dir: Path, ours: Path | None) -> bool:
    """After a start that failed: remove the run folder this launch made, with the logs,
    ledger and recording it wrote there (the error was shown in full), and the empty
    folders above it that it made; nothing else is touched. True when it was removed."""
    import shutil

    if ours is None or not run_dir.is_dir():
        return False
    written = {".log", ".db", ".mcap", ".db-wal", ".db-shm", ".tmp", ".json"}  # .json: the Foxglove layout
    if any(p.suffix not in written for p in run_dir.rglob("*") if p.is_file()):
        return False  # something we did not write: leave the folder alone
    shutil.rmtree(run_dir, ignore_errors=True)
    for folder in run_dir.parents:
        if not folder.is_relative_to(ours) or any(folder.iterdir()):
            break
        folder.rmdir()
    return not run_dir.exists()


def start(fleet: Fleet, specs: list[ProcessSpec]) -> None:
    """The router first, then everything else at once, waiting for each ready line
    (RuntimeError, naming the process and its log, if one does not come up)."""
    fleet.up()


def qubot_names(specs: list[ProcessSpec]) -> list[str]:
    return [s.name for s in specs if s.module == NODE_MODULES["qubot"]]


class LogFollower:
    """The children's output as it grows, line by line with the child's name (what
    `launch --follow` prints, like `ros2 launch`): reads each log from where it left off."""

    def __init__(self, fleet: Fleet) -> None:
        self._fleet = fleet
        self._offsets: dict[str, int] = {}
        self._partial: dict[str, bytes] = {}

    def lines(self) -> list[tuple[str, str]]:
        out: list[tuple[str, str]] = []
        for child in self._fleet.children:
            name = child.spec.name
            if child.log_path is None:  # a child without a log file has nothing to follow
                continue
            try:
                with open(child.log_path, "rb") as fh:
                    fh.seek(self._offsets.get(name, 0))
                    data = fh.read()
            except OSError:
                continue
            self._offsets[name] = self._offsets.get(name, 0) + len(data)
            *done, rest = (self._partial.get(name, b"") + data).split(b"\n")
            self._partial[name] = rest
            out += [(name, raw.decode("utf-8", "replace").rstrip()) for raw in done]
        return out
