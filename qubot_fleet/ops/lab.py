"""A throw-away mesh for experiments: a router and a qnet as real child processes.

Why: `experiment chsh` and `experiment cooperative` measure across process boundaries,
as the fleet does, without asking the user to launch anything first. The children are
the launcher's (`ops.launcher.Fleet`, on the one supervisor), so they are stopped
however the run ends.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from qubot_fleet.ops.fleet_plan import NODE_MODULES, qnet_spec, router_spec
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import Supervisor, free_port


def local_router(supervisor: Supervisor, timeout: float = 30.0) -> str:
    """A router on a free loopback port, under `supervisor`; its endpoint once it is ready."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    supervisor.spawn(router_spec(endpoint), ready_timeout=timeout)
    return endpoint


@contextlib.contextmanager
def local_mesh(
    fleet: str = "default",
    qnet_args: list[str] | None = None,
    extra: list[ProcessSpec] | None = None,
    run_dir: Path | None = None,
) -> Iterator[tuple[str, Fleet]]:
    """Start a router on a free loopback port and (unless qnet_args is None) qnet.

    Yields (endpoint, fleet); `extra` specs get `-e ENDPOINT` appended; all but the
    router start at once once it is up, and are waited for.
    """
    with contextlib.ExitStack() as stack:
        if run_dir is None:
            run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="qf-lab-")))
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        specs = [router_spec(endpoint)]
        if qnet_args is not None:
            specs.append(qnet_spec(fleet, qnet_args, endpoint))
        for spec in extra or []:
            specs.append(dataclasses.replace(spec, args=[*spec.args, "-e", endpoint]))
        lab = stack.enter_context(Fleet(specs, run_dir, restart="never", grace=3.0))
        lab.up()
        yield endpoint, lab


class TaskRunner:
    """Hands tasks straight to qubots' `assign` queryables and waits for the final event,
    as the mainframe does (the task protocol), so a lab needs no mainframe."""

    def __init__(self, session: Any, fleet: str) -> None:
        import queue

        from qubot_fleet.contract.keys import Keys

        self.session = session
        self.keys = Keys(fleet)
        self.events: queue.Queue[bytes] = queue.Queue()
        self.sub = session.declare_subscriber(
            self.keys.all_events, lambda s: self.events.put(bytes(s.payload.to_bytes()))
        )
        self.n = 0
        # No wait here: the subscription is declared before any assignment is sent, so it
        # reaches each qubot (directly or through the router) ahead of its task.

    def run(self, qubot: str, kind: str, params: dict[str, Any], timeout: float = 60.0) -> Any:
        import queue
        import time

        from qubot_fleet.contract import messages as m
        from qubot_fleet.contract.codec import decode
        from qubot_fleet.mesh.matching import wait_matching
        from qubot_fleet.mesh.rpc import call

        self.n += 1
        task_id = f"{kind}-{self.n}"
        now = m.now_ns()
        rec = m.TaskRecord(
            task_id=task_id,
            request_id=task_id,
            kind=kind,
            params=params,
            state="assigned",
            qubot=qubot,
            attempts=1,
            created_ns=now,
            updated_ns=now,
        )
        key = self.keys.qubot_assign(qubot)
        if not wait_matching(self.session, key, "queryable", timeout=10):  # a qubot just started may not be known yet
            raise RuntimeError(f"no qubot {qubot} on the mesh (nothing answers {key})")
        ack = call(self.session, key, m.Ack, m.Assignment(task=rec, attempt=1), timeout=5)
        if not ack.accepted:
            raise RuntimeError(f"{qubot} refused {kind}: {ack.reason}")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                ev = decode(self.events.get(timeout=0.5), m.TaskEvent)
            except queue.Empty:
                continue
            if ev.task_id == task_id and ev.event in m.FINAL_STATES:
                return ev
        raise RuntimeError(f"{task_id} on {qubot} did not finish within {timeout:g} s")

    def close(self) -> None:
        self.sub.undeclare()


def comms_specs(fleet: str, qubots: list[str], rate: float = 50.0, qkd_secret: Path | None = None) -> list[ProcessSpec]:
    """Qubot processes for a comms lab (started by `local_mesh(extra=...)`), sharing the
    pre-shared QKD secrets file `qkd_secret` if given (`write_qkd_secrets`)."""
    secret = ["--qkd-secret", str(qkd_secret)] if qkd_secret is not None else []
    return [
        ProcessSpec(
            q,
            ["--id", q, "--fleet", fleet, "--rate", f"{rate:g}", "--seed", str(10 + i), *secret],
            ready=f"qubot {q} ready",
            module=NODE_MODULES["qubot"],
        )
        for i, q in enumerate(qubots)
    ]


def write_qkd_secrets(path: Path, qubots: list[str]) -> Path:
    """A fresh pre-shared secret for every pair of `qubots` (contract.qkd_secrets), in a new
    file only readable by its owner; an existing file is kept as it is (never overwritten)."""
    from qubot_fleet.contract.qkd_secrets import new_secrets

    if not path.exists():
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(new_secrets(qubots))
    return path
