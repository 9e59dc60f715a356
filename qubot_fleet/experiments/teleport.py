"""Teleporting random qubit states between two real qubot processes: `experiment teleport`.

A router, qnet and two qubots; each state is a teleport task from q01 to q02 through
the task protocol (`ops.lab.TaskRunner`); qnet checks the fidelity of what arrived,
which over a pair depolarized with p should be 1 - p/2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.ops.lab import TaskRunner, comms_specs, local_mesh
from qubot_fleet.progress import Progress


def run_teleport(states: int, depolarize: float, seed: int, progress: Progress | None = None) -> dict[str, Any]:
    """`states` random states (amplitudes normal, seeded) teleported; the fidelities' mean,
    min and max against 1 - p/2. RuntimeError if a task did not complete."""
    rng = np.random.default_rng(seed)
    fids = []
    qnet_args = ["--seed", str(seed), "--depolarize", str(depolarize)]
    with (
        local_mesh("lab", qnet_args, extra=comms_specs("lab", ["q01", "q02"])) as (endpoint, _),
        open_session(MeshOptions(mode="peer", connect=[endpoint])) as session,
    ):
        runner = TaskRunner(session, "lab")
        for i in range(states):
            a = rng.normal(size=4)
            ev = runner.run("q01", "teleport", {"peer": "q02", "state": [[a[0], a[1]], [a[2], a[3]]]})
            if ev.event != "completed":
                raise RuntimeError(f"teleport {i + 1} {ev.event}: {ev.error}")
            fids.append(float(ev.result["fidelity"]))
            if progress is not None:
                progress(i + 1, states)
        runner.close()
    return {
        "states": states,
        "depolarize": depolarize,
        "fidelity_mean": sum(fids) / len(fids),
        "fidelity_min": min(fids),
        "fidelity_max": max(fids),
        "formula": 1 - depolarize / 2,
    }


def summary_line(out: dict[str, Any]) -> str:
    return (
        f"teleport q01 -> q02: {out['states']} random states, depolarize {out['depolarize']:g}: fidelity mean "
        f"{out['fidelity_mean']:.6f} (min {out['fidelity_min']:.6f}, max {out['fidelity_max']:.6f}); "
        f"1 - p/2 = {out['formula']:.6f}"
    )
