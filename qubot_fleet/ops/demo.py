"""`qubot-fleet demo`: a fleet end to end, on embedded defaults, in under a minute.

Launches the fleet, hands out a scripted mix of tasks through the mainframe's wire
contract (as any client would), waits for them to be final, and stops the fleet so the
recording is finished. The command prints what comes back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import NoReply, RequestError, call
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.ops import local_fleet
from qubot_fleet.ops.fleet_plan import FleetPlan
from qubot_fleet.ops.launcher import Fleet, ProcessSpec

SUMMARY_HEADERS = ("task", "kind", "qubot", "state", "moves", "waited", "oracle", "result")
POLL_S = 0.5


def script(fleet_has_qnet: bool, qubots: list[str]) -> list[dict[str, Any]]:
    """The demo's tasks: the paper's navigation example, learning, patrol surveys, and
    (with qnet) quantum communication between two qubots."""
    tasks: list[dict[str, Any]] = [
        {"kind": "navigate", "params": {"goal": [8, 8]}, "priority": 7},
        {"kind": "navigate", "params": {"goal": [2, 2]}},
        {"kind": "navigate", "params": {"goal": [10, 10]}},
        # QRL from the north-west corner into the start room (8 moves): learns in seconds.
        {
            "kind": "learn",
            "params": {"algorithm": "qrl", "episodes": 80, "alpha": 0.1, "seed": 1, "start": [0, 0], "goal": [4, 4]},
        },
        {"kind": "survey", "params": {"cells": [[r, 12] for r in range(13)], "sensor": "squid"}},
        {"kind": "survey", "params": {"cells": [[r, 12] for r in range(13)], "sensor": "hall"}, "priority": 3},
    ]
    if fleet_has_qnet and len(qubots) >= 2:
        tasks.append({"kind": "qkd", "params": {"peer": qubots[1], "bits": 8192}, "qubot": qubots[0]})
        tasks.append(
            {
                "kind": "teleport",
                "params": {"peer": qubots[3 % len(qubots)], "state": [[0.6, 0.0], [0.0, 0.8]]},
                "qubot": qubots[2 % len(qubots)],
            }
        )
    return tasks


def run_demo(
    plan: FleetPlan,
    specs: list[ProcessSpec],
    run_dir: Path,
    timeout: float,
    stop: Callable[[], bool],
    say: Callable[[str], None],
    on_progress: Callable[[int, int], None] | None = None,
) -> list[m.TaskRecord]:
    """Start the fleet, submit the script, follow it until every task is final (or
    `timeout`, or `stop()`), stop the fleet; the tasks' last records, oldest first.
    `say` gets a line at each stage; RuntimeError if a process or a submit fails."""
    keys = Keys(plan.fleet)
    qubots = local_fleet.qubot_names(specs)
    has_qnet = any(s.name == "qnet" for s in specs)
    t0 = time.monotonic()
    say(f"demo: starting router, mainframe{', qnet' if has_qnet else ''} and {len(qubots)} qubots in {run_dir}")
    records: dict[str, m.TaskRecord] = {}
    with Fleet(specs, run_dir, restart="never", start=plan.start) as fleet:
        local_fleet.start(fleet, specs)
        say(f"demo: fleet up in {time.monotonic() - t0:.1f} s; submitting tasks")
        for note in plan.notes:
            say(f"demo: {note}")
        if plan.foxglove:
            say(f"demo: watch it live in Foxglove at ws://{plan.foxglove}; layout: {plan.layout}")
        with open_session(MeshOptions(mode="client", connect=[plan.endpoint])) as session:
            for i, spec in enumerate(script(has_qnet, qubots)):
                req = m.TaskRequest(request_id=f"demo-{i}", **spec)
                try:
                    rec = call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=5)
                except (RequestError, NoReply) as exc:
                    raise RuntimeError(f"submit {spec['kind']} failed: {exc}") from None
                records[rec.task_id] = rec
            deadline = time.monotonic() + timeout
            while not stop() and time.monotonic() < deadline:
                for rec in call(session, keys.mainframe_tasks, m.TaskList, timeout=5).tasks:
                    if rec.task_id in records:
                        records[rec.task_id] = rec
                done = sum(r.state in m.FINAL_STATES for r in records.values())
                if on_progress is not None:
                    on_progress(done, len(records))
                if done == len(records):
                    break
                time.sleep(POLL_S)
        say("demo: stopping the fleet (the mainframe finishes the recording)")
    return sorted(records.values(), key=lambda r: r.created_ns)


def summary_row(rec: m.TaskRecord) -> list[str]:
    """One task under SUMMARY_HEADERS: what it did, in its kind's words (the CLI's too)."""
    from qubot_fleet.contract.tasks import result_summary

    res = rec.result or {}
    moves = res.get("moves", res.get("greedy_path_length", ""))
    oracle = res.get("oracle_queries", "")
    waited = f"{float(res['waited_s']):.1f} s" if "waited_s" in res else ""  # for cells other qubots held
    learned = result_summary(rec.kind, rec.result, rec.error)
    return [rec.task_id, rec.kind, rec.qubot or "-", rec.state, str(moves), waited, str(oracle), learned]
