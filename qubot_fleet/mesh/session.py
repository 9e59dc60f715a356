"""Open zenoh sessions from a JSON5 file, `ZENOH_CONFIG`, or the zenoh examples' flags.

Precedence: `-c/--config FILE`, else the file named by `ZENOH_CONFIG`, else zenoh's
defaults; then the flags on top. With no configuration at all a process works on one
machine: it connects to a router on loopback (`qubot-fleet router`, port 7447), listens
on loopback only, and multicast scouting is off, so nothing leaks onto the LAN.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
CONNECT_ENV = "QUBOT_FLEET_CONNECT"  # endpoints (comma-separated) used when no -e is given
DEFAULT_LISTEN = "tcp/127.0.0.1:0"
MODES = ("peer", "client", "router")


class MeshConfigError(ValueError):
    """The zenoh config file is missing or unreadable. Every command that opens a session
    meets it the same way, so the CLI answers it centrally: one line, exit code 2."""


class NoRouter(MeshConfigError):
    """A client found no router at its endpoints: said in one line, not zenoh's raw text."""


@dataclass
class MeshOptions:
    """What the mesh flags say; `None` leaves the config file's (or zenoh's) value."""

    mode: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    mode_given: bool = True  # False when `mode` is only the command's default


def add_mesh_arguments(parser: argparse.ArgumentParser, default_mode: str = "peer", mode_note: str = "") -> None:
    g = parser.add_argument_group("mesh (zenoh)")
    g.add_argument(
        "-m", "--mode", choices=MODES, default=None, help=f"zenoh session mode (default: {default_mode}{mode_note})"
    )
    g.add_argument(
        "-e",
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, repeatable (default: none)"
        if default_mode == "router"
        else f"endpoint to connect to, repeatable (default: ${CONNECT_ENV} if set, else {DEFAULT_ROUTER})",
    )
    g.add_argument(
        "-l",
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ROUTER if default_mode == 'router' else DEFAULT_LISTEN})"
        if default_mode != "client"
        else "endpoint to listen on, repeatable (default: none: a client only connects)",
    )
    g.add_argument(
        "-c", "--config", default=None, metavar="FILE", help="zenoh JSON5 config file (default: $ZENOH_CONFIG if set)"
    )
    parser.set_defaults(_default_mode=default_mode)


def options_from_args(args: argparse.Namespace) -> MeshOptions:
    mode = args.mode or getattr(args, "_default_mode", "peer")
    return MeshOptions(
        mode=mode,
        connect=list(args.connect or []) or (env_endpoints() if mode != "router" else []),
        listen=list(args.listen or []),
        config_file=args.config,
        mode_given=args.mode is not None,
    )


def env_endpoints() -> list[str]:
    """The endpoints `QUBOT_FLEET_CONNECT` names (comma-separated), for a command without -e."""
    return [e.strip() for e in os.environ.get(CONNECT_ENV, "").split(",") if e.strip()]


def mesh_argv(opts: MeshOptions) -> list[str]:
    """The flags that reproduce `opts`, for starting a child process on the same mesh."""
    argv: list[str] = []
    if opts.config_file:
        argv += ["-c", opts.config_file]
    for ep in opts.connect:
        argv += ["-e", ep]
    return argv


def build_config(opts: MeshOptions) -> Any:
    import zenoh

    path = opts.config_file or os.environ.get("ZENOH_CONFIG")
    if path:
        if not os.path.isfile(path):
            raise MeshConfigError(f"zenoh config file not found: {path}")
        try:
            conf = zenoh.Config.from_file(path)
        except Exception as exc:  # zenoh.ZError: not JSON5, unknown key, bad value
            reason = (str(exc).splitlines() or [type(exc).__name__])[0].split(" at /")[0].strip()
            raise MeshConfigError(f"zenoh config file {path}: {reason}") from None
        from_file = True
    else:
        conf = zenoh.Config()
        from_file = False
    mode = opts.mode or "peer"
    if from_file and not getattr(opts, "mode_given", True) and mode != "router":
        # The file's own mode wins over a command's default (a secure config says
        # `client`: behind an access-controlled router, peers would not be routed).
        file_mode = json.loads(conf.get_json("mode"))
        mode = file_mode if file_mode in MODES else mode

    def put(key: str, value: Any) -> None:
        conf.insert_json5(key, json.dumps(value))

    put("mode", mode)
    if opts.connect:
        put("connect/endpoints", list(opts.connect))
    elif not from_file and mode != "router":
        put("connect/endpoints", [DEFAULT_ROUTER])
    if opts.listen:
        put("listen/endpoints", list(opts.listen))
    elif not from_file:
        put(
            "listen/endpoints", [DEFAULT_ROUTER] if mode == "router" else ([] if mode == "client" else [DEFAULT_LISTEN])
        )
    if not from_file:
        put("scouting/multicast/enabled", False)
        if mode == "peer":
            # A peer keeps retrying its router, so a restarted router is found again.
            put("connect/timeout_ms", {"router": -1, "peer": -1, "client": 0})
            put("connect/exit_on_failure", {"router": False, "peer": False, "client": True})
    return conf


def open_session(opts: MeshOptions | argparse.Namespace) -> Any:
    """Open a session; the caller closes it (`with open_session(...) as session:`)."""
    import zenoh

    if isinstance(opts, argparse.Namespace):
        opts = options_from_args(opts)
    try:
        return zenoh.open(build_config(opts))
    except MeshConfigError:
        raise
    except Exception as exc:  # zenoh.ZError
        if "Unable to connect" not in str(exc):
            raise
        where = ", ".join(opts.connect or [DEFAULT_ROUTER])
        raise NoRouter(
            f"no zenoh router at {where}: start one with `qubot-fleet router` or pass -e ENDPOINT "
            f"(or set {CONNECT_ENV})"
        ) from None


WAIT_RETRY_S = 1.0


class _Stop(Protocol):
    def wait(self, timeout: float) -> bool: ...

    def is_set(self) -> bool: ...


def open_when_reachable(opts: MeshOptions | argparse.Namespace, stop: _Stop, note: Callable[[str], None]) -> Any | None:
    """A daemon's session: like `open_session`, but while no router answers it waits
    (retrying every WAIT_RETRY_S, saying so once through `note`) instead of failing, so a
    qubot or mainframe started or restarted while its router is down comes up with it.
    None when `stop` is set first. The CLI uses `open_session` and gives up at once."""
    waited = False
    while not stop.is_set():
        try:
            session = open_session(opts)
        except NoRouter as exc:
            if not waited:
                note(f"{exc}; waiting for it (Ctrl-C to stop)")
                waited = True
            stop.wait(WAIT_RETRY_S)
            continue
        if waited:
            note("router reached")
        return session
    return None


def describe(opts: MeshOptions) -> str:
    from_file = opts.config_file and not opts.mode_given and opts.mode != "router"
    parts = ["mode=(from config)" if from_file else f"mode={opts.mode or 'peer'}"]
    if opts.connect:
        parts.append("connect=" + ",".join(opts.connect))
    if opts.listen:
        parts.append("listen=" + ",".join(opts.listen))
    if opts.config_file:
        parts.append(f"config={opts.config_file}")
    return " ".join(parts)
