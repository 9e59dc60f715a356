"""A zenoh router as a Python zenoh session in router mode: how a host joins the mesh.

`python -m qubot_fleet.nodes.router -l tcp/0.0.0.0:7447` (or `qubot-fleet router`).
"""

from __future__ import annotations

import argparse
import logging
import sys

import zenoh

from qubot_fleet.mesh.session import (
    DEFAULT_ROUTER,
    MeshOptions,
    add_mesh_arguments,
    describe,
    open_session,
    options_from_args,
)
from qubot_fleet.nodes.entry import UsageError, run_main
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging

log = logging.getLogger("qubot_fleet.router")


def run_router(opts: MeshOptions, stop: StopFlag) -> int:
    opts.mode = "router"
    init_zenoh_logging()
    with open_session(opts) as session:
        locators = [str(x) for x in session.info.locators()] if hasattr(session.info, "locators") else []
        listening = " ".join(locators) or ", ".join(opts.listen or [DEFAULT_ROUTER])
        log.info("router %s up (%s) %s", session.zid(), describe(opts), " ".join(locators))
        print(f"router ready {session.zid()} listening on {listening}", flush=True)  # standalone: say where
        while not stop.wait(0.5):
            pass
        log.info("router stopping on %s", stop.signal_name or "request")
    return 0


def run(args: argparse.Namespace) -> int:
    opts = options_from_args(args)
    try:
        return run_router(opts, StopFlag())
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    except zenoh.ZError as exc:  # e.g. a port in use, a TLS file missing: zenoh says which
        raise UsageError(f"router cannot start: {str(exc).split(' at /')[0]}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_mesh_arguments(parser, default_mode="router")


def main(argv: list[str] | None = None) -> int:
    return run_main("router", "a zenoh router (one per host; processes connect to it)", add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
