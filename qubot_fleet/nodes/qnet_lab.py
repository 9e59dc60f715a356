"""A throw-away mesh for experiments: a router and a qnet as real child processes.

Why: `experiment chsh` and `experiment cooperative` measure across process boundaries,
as the fleet does, without asking the user to launch anything first. The children are
the launcher's (`nodes.launcher.Fleet`), so they are stopped however the run ends.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path
from typing import Iterator

from qubot_fleet.nodes.launcher import Fleet, ProcessSpec, free_port


@contextlib.contextmanager
def local_mesh(
    fleet: str = "default",
    qnet_args: list[str] | None = None,
    extra: list[ProcessSpec] | None = None,
    run_dir: Path | None = None,
) -> Iterator[tuple[str, Fleet]]:
    """Start a router on a free loopback port and (unless qnet_args is None) qnet.

    Yields (endpoint, fleet); `extra` specs get `-e ENDPOINT` appended and are started
    after qnet, all at once, then waited for.
    """
    with contextlib.ExitStack() as stack:
        if run_dir is None:
            run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="qf-lab-")))
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        specs = [ProcessSpec("router", ["router", "-l", endpoint], ready="router ready", critical=True)]
        if qnet_args is not None:
            specs.append(ProcessSpec("qnet", ["qnet", "--fleet", fleet, *qnet_args, "-e", endpoint], ready="qnet ready"))
        for spec in extra or []:
            specs.append(ProcessSpec(spec.name, [*spec.args, "-e", endpoint], ready=spec.ready))
        lab = stack.enter_context(Fleet(specs, run_dir, restart="never", grace=3.0))
        lab.start([s.name for s in specs[: 2 if qnet_args is not None else 1]])
        if extra:
            lab.start_all_then_wait([s.name for s in extra])
        yield endpoint, lab
