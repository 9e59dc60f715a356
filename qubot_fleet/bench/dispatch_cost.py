"""The total cost of the assignments, batch against single auctions, on one task stream.

"Total cost" is the sum of the winning bids over all tasks: for `navigate` a bid is the
route length in cells from the qubot's cell to the goal, so the total is the cells the
fleet is sent to drive. A latency run on the real fleet cannot compare the two auctions
on equal terms (which qubot is free when depends on timing), so this replays the same
seeded goals, the same fleet (`spread_starts`, `qubot_ids`) and the same closed loop
(at most `concurrency` tasks in flight, the next submitted as one completes) through the
real pure `Dispatcher`, once per auction, with model qubots: each bids its route length
(a decline "busy" while it holds a task), acknowledges at once, drives at `rate` cells
a second and ends at the goal. Same bids, same clock: the only difference is the
auction. Per round the matching minimises the total, and each round of several tasks is
also scored, on its own bids, as one-at-a-time auctions would have awarded it (each task
in queue order to the cheapest qubot left): there the matching is never worse when both
place as many tasks. Over a whole stream that is not a theorem (a round's choice moves
the qubots the next round sees, and the streams diverge), so it is measured.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

from qubot_fleet.contract.messages import Ack, Bid, TaskEvent, TaskRequest
from qubot_fleet.dispatch.actions import Action, PublishRecord, QueryBids, SendAssignment
from qubot_fleet.dispatch.auction import award
from qubot_fleet.dispatch.config import AUCTIONS
from qubot_fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig
from qubot_fleet.ops.fleet_plan import qubot_ids, spread_starts
from qubot_fleet.progress import Progress
from qubot_fleet.world.grid import Cell, World

MS = 1_000_000
T0 = 1_700_000_000_000_000_000
REPLY_MS = 5  # a round's replies arrive this long after its query (a quiet machine: a few ms)
TICK_MS = 50  # the mainframe loop's tick


@dataclass
class CostRun:
    auction: str
    assigned: int = 0
    total: float = 0.0  # the sum of the winning bids (cells to drive)
    rounds: int = 0
    tasks_per_round: float = 0.0
    seconds: float = 0.0  # simulated time to run the stream
    # the rounds of more than one task, on their own bids: the matching's total against
    # one auction per task in queue order (each to the cheapest qubot left), same bids
    multi_rounds: int = 0
    matched: float = 0.0
    one_by_one: float = 0.0
    placed_matched: int = 0
    placed_one_by_one: int = 0


def one_by_one(order: list[str], costs: dict[str, dict[str, float]]) -> tuple[int, float]:
    """What single auctions would award on the same bids: each task in queue order to the
    cheapest qubot still free (ties to the lowest id); (tasks placed, total cost)."""
    taken: set[str] = set()
    total = 0.0
    for t in order:
        bids = sorted((c, q) for q, c in costs.get(t, {}).items() if q not in taken)
        if bids:
            taken.add(bids[0][1])
            total += bids[0][0]
    return len(taken), total


@dataclass(order=True)
class _Due:
    at: int
    seq: int
    what: str = field(compare=False)
    data: object = field(compare=False, default=None)


def replay_costs(
    world: World,
    goals: list[Cell],
    n_qubots: int,
    concurrency: int,
    auction: str,
    rate: float = 10.0,
    progress: Progress | None = None,
) -> CostRun:
    """Run `goals` through a Dispatcher with `auction` ("batch" or "single"); see the module."""
    ids = qubot_ids(n_qubots)
    cells: dict[str, Cell] = dict(zip(ids, spread_starts(world, n_qubots), strict=True))
    holding: dict[str, str] = {}  # qubot -> task id it drives
    goal_of: dict[str, Cell] = {}
    distances: dict[Cell, object] = {}
    d = Dispatcher(DispatcherConfig(batch_max=AUCTIONS[auction], progress_every_s=3600.0, underway_within_s=3600.0))
    out = CostRun(auction)
    queue: list[_Due] = []
    seq = itertools.count()
    now = T0
    submitted = in_flight = 0

    def route(qubot: str, goal: Cell) -> float:
        if goal not in distances:
            distances[goal] = world.distances_to(goal)
        return float(distances[goal][cells[qubot]])  # type: ignore[index]

    def due(delay_ms: float, what: str, data: object = None) -> None:
        heapq.heappush(queue, _Due(now + int(delay_ms * MS), next(seq), what, data))

    def take(actions: list[Action]) -> None:
        for a in actions:
            if isinstance(a, QueryBids):
                due(REPLY_MS, "bids", a)
            elif isinstance(a, SendAssignment):
                due(1, "ack", a)
            elif isinstance(a, PublishRecord) and a.record.state == "assigned":
                rec = a.record
                out.assigned += 1
                out.total += route(rec.qubot or "", goal_of[rec.task_id])

    def compare(rnd: QueryBids, bids: list[Bid]) -> None:
        costs: dict[str, dict[str, float]] = {}
        for b in bids:
            if b.cost is not None:
                costs.setdefault(b.task_id, {})[b.qubot] = b.cost
        won = award(list(rnd.tasks), costs)
        placed, total = one_by_one([t.task_id for t in rnd.tasks], costs)
        out.multi_rounds += 1
        out.matched += sum(a.cost for a in won)
        out.placed_matched += len(won)
        out.one_by_one += total
        out.placed_one_by_one += placed

    def submit() -> None:
        nonlocal submitted, in_flight
        if submitted >= len(goals):  # two completions in the same millisecond both asked
            return
        goal = goals[submitted]
        request = TaskRequest(request_id=f"r{submitted}", kind="navigate", params={"goal": list(goal)})
        rec, _, actions = d.submit(request, now)
        goal_of[rec.task_id] = goal
        submitted += 1
        in_flight += 1
        take(actions)

    for q in ids:
        take(d.qubot_appeared(q, now))
    for i in range(min(concurrency, len(goals))):
        due(i, "submit")
    due(TICK_MS, "tick")
    while queue and (submitted < len(goals) or in_flight):
        item = heapq.heappop(queue)
        now = item.at
        if item.what == "submit":
            submit()
        elif item.what == "tick":
            take(d.tick(now))
            due(TICK_MS, "tick")
        elif item.what == "bids" and isinstance(item.data, QueryBids):
            rnd = item.data
            goals_now = {t.task_id: goal_of[t.task_id] for t in rnd.tasks}
            bids = [
                Bid(task_id=t, qubot=q, cost=None, declined=True, reason="busy")
                if q in holding
                else Bid(task_id=t, qubot=q, cost=route(q, goals_now[t]))
                for q, tasks in rnd.asks
                for t in tasks
            ]
            if len(rnd.tasks) > 1:
                compare(rnd, bids)
            take(d.bids_collected(rnd.auction, bids, now))
        elif item.what == "ack" and isinstance(item.data, SendAssignment):
            send = item.data
            a = send.assignment
            ack = Ack(task_id=a.task.task_id, qubot=send.qubot, attempt=a.attempt)
            take(d.assign_result(send.qubot, a, ack, None, now))
            holding[send.qubot] = a.task.task_id
            drive_ms = 1e3 * route(send.qubot, goal_of[a.task.task_id]) / rate
            due(max(drive_ms, 1.0), "done", (send.qubot, a.attempt))
        elif item.what == "done" and isinstance(item.data, tuple):
            qubot: str = item.data[0]
            attempt: int = item.data[1]
            task_id = holding.pop(qubot)
            cells[qubot] = goal_of[task_id]
            ev = TaskEvent(task_id=task_id, qubot=qubot, attempt=attempt, event="completed", seq=0, stamp_ns=now)
            take(d.task_event(ev, now))
            in_flight -= 1
            if submitted < len(goals):
                due(1, "submit")
            if progress is not None and submitted % 100 == 0:
                progress(text=f"cost replay ({auction}): {submitted}/{len(goals)} tasks")
    out.rounds = d.stats["rounds"]
    out.tasks_per_round = d.stats["round-tasks"] / out.rounds if out.rounds else 0.0
    out.seconds = (now - T0) / 1e9
    return out


def cost_lines(runs: list[CostRun]) -> list[str]:
    """The comparison in words: total cost per auction, and batch against single."""
    by = {r.auction: r for r in runs}
    lines = [
        f"total cost ({r.auction} auctions, replayed): {r.total:,.0f} cells over {r.assigned} assignments, "
        f"{r.rounds} rounds ({r.tasks_per_round:.2f} tasks a round), stream done in {r.seconds:.1f} s simulated"
        for r in runs
    ]
    if "batch" in by and "single" in by and by["single"].total > 0:
        b, s = by["batch"].total, by["single"].total
        verdict = "not worse" if b <= s else "WORSE"
        lines.append(
            f"batch / single total cost over the stream: {b / s:.4f} ({verdict}; same goals, fleet and clock, "
            "but each auction's choices move the qubots the next round sees, so streams diverge)"
        )
    for r in runs:
        if r.multi_rounds:
            lines.append(
                f"per round, same bids ({r.auction} replay, {r.multi_rounds} rounds of 2+ tasks): the matching placed "
                f"{r.placed_matched} tasks for {r.matched:,.0f} cells; one auction per task would place "
                f"{r.placed_one_by_one} for {r.one_by_one:,.0f}"
            )
    return lines
