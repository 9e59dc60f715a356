"""A partition of one host while its qubots hold tasks: requeued after the lease, completed
elsewhere, and what the cut qubots say late after the heal (counted, never applied).

Why its own module: the partition phase is a protocol of its own (find a held task, cut,
follow, heal, watch) that `bench mesh` runs after its closed loop, clean or shaped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.bench.faultlab.netns import Hosts
from qubot_fleet.bench.mesh_fleet import Watch


@dataclass
class Partition:
    host: int
    held: list[str] = field(default_factory=list)  # tasks the cut host's qubots held at the cut
    requeued_s: list[float] = field(default_factory=list)  # cut -> queued again, per held task
    completed_elsewhere: int = 0
    final_before_heal: dict[str, str] = field(default_factory=dict)
    changed_after_heal: int = 0  # held tasks whose final record changed after the heal (should be 0)
    rejected_before: dict[str, int] = field(default_factory=dict)
    rejected_after: dict[str, int] = field(default_factory=dict)


def cut_and_heal(
    net: Hosts,
    victim: int,
    n: int,
    host_of: dict[str, int],
    watch: Watch,
    submit: Callable[[int], str | None],
    mainframe_state: Callable[[], Any],
    say: Callable[[str], None],
) -> Partition:
    """Cut `victim` while its qubots hold tasks; follow those tasks; heal; count what comes late."""
    from qubot_fleet.contract.messages import FINAL_STATES

    p = Partition(host=victim)
    tids: list[str] = []
    for i in range(4 * n):  # one at a time until a qubot of the victim holds one
        t = submit(10_000 + i)
        if t is None:
            continue
        tids.append(t)
        awarded = watch.until(lambda: tids[-1] in watch.first_assigned, 30)
        if awarded and host_of.get(watch.first_assigned[t][1]) == victim:
            break
    st = mainframe_state()
    p.rejected_before = dict(st.rejected) if st is not None else {}
    net.partition(victim)
    cut_ns = time.time_ns()
    say(f"host {victim} cut off; waiting for the lease")
    p.held = [
        t
        for t in tids
        if (r := watch.latest.get(t)) is not None
        and r.state not in FINAL_STATES
        and r.qubot
        and host_of.get(r.qubot) == victim
    ]

    def settled() -> bool:
        return all((r := watch.latest.get(t)) is not None and r.state in FINAL_STATES for t in p.held)

    watch.until(settled, 90)
    for t in p.held:
        back = next((ns for ns, r in watch.seen if r.task_id == t and r.state == "queued" and ns > cut_ns), None)
        if back is not None:
            p.requeued_s.append((back - cut_ns) / 1e9)
        r = watch.latest.get(t)
        if r is not None:
            p.final_before_heal[t] = r.state
            if r.state == "completed" and r.qubot and host_of.get(r.qubot) != victim:
                p.completed_elsewhere += 1
    say(f"healing host {victim}")
    net.heal(victim)
    watch.until(lambda: False, 15)  # the cut qubots reconnect and say what they kept; 15 s to hear it
    before = {t: watch.latest[t].model_dump_json() for t in p.held if t in watch.latest}
    watch.drain(0.1)
    p.changed_after_heal = sum(1 for t, js in before.items() if watch.latest[t].model_dump_json() != js)
    st = mainframe_state()
    p.rejected_after = dict(st.rejected) if st is not None else {}
    return p
