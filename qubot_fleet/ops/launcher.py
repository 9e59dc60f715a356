"""A whole fleet as separate processes: started in order, kept running, stopped cleanly.

A router, the mainframe, optionally qnet, and N qubots (`ops.fleet_plan` says which),
each `python -m qubot_fleet ...` with its own log file in the run folder, under the one
supervisor (`ops.supervisor`). What is the fleet's own here: the router starts first
because every other process connects to it; then the rest start at once (qubots take
seconds each) and are waited for; a child that fails is restarted with backoff up to a
cap; the router or the mainframe gone for good ends the fleet; on stop every child gets
SIGINT (the mainframe finishes its recording), then SIGTERM, then SIGKILL.

With `start="zygote"` the qubots (specs with `fork`) are forked by a zygote
(`ops.zygote`), itself a child of the fleet started right after the router: they share
its imported stack and start in a fraction of a spawn's time. A zygote that is gone
sends the next start to spawn; the router, mainframe and qnet are always spawned.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from qubot_fleet.ops.forked import ZygoteClient
from qubot_fleet.ops.process import Ladder, ProcessSpec
from qubot_fleet.ops.supervisor import Restart, RestartPolicy, Supervisor

Start = Literal["zygote", "spawn"]
STARTS: tuple[Start, ...] = ("zygote", "spawn")


class Fleet(Supervisor):
    """The children of one launch, logging to `<run_dir>/<name>.log`. Use as a context
    manager: stopping is guaranteed."""

    def __init__(
        self,
        specs: list[ProcessSpec],
        run_dir: Path,
        restart: Restart = "on-failure",
        max_restarts: int = 5,
        backoff: float = 1.0,
        backoff_cap: float = 30.0,
        grace: float = 5.0,
        start: Start = "spawn",
    ) -> None:
        zygote = ZygoteClient.new() if start == "zygote" and any(s.fork for s in specs) else None
        super().__init__(
            [*specs, *([zygote.spec()] if zygote else [])],
            log_dir=run_dir,
            policy=RestartPolicy(restart, max_restarts, backoff, backoff_cap),
            ladder=Ladder.of(grace),
            forker=zygote,
        )
        self.run_dir = run_dir
        self.zygote = zygote

    def __enter__(self) -> Fleet:
        return self

    def first(self) -> list[str]:
        """What starts before everything else, each waited for: the router (everyone
        connects to it) and the zygote (the qubots come from it)."""
        return [c.name for c in self.children if c.name in ("router", "zygote")]

    def up(self, ready_timeout: float = 60.0) -> None:
        """The router and the zygote first (together), then all the others at once, each waited for;
        ProcessError names the first that did not get ready."""
        first = self.first()
        self.start_all_then_wait(first, ready_timeout)  # neither needs the other
        self.start_all_then_wait([c.name for c in self.children if c.name not in first], ready_timeout)
