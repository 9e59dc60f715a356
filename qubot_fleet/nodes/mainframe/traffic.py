"""The mainframe's traffic desk: one `TrafficSchedule` per map, served on `mainframe/traffic`.

Why the desk answers on the query thread and not through the loop: a qubot waits for
its grant before every step, so the answer must come in milliseconds whatever the
dispatcher is doing; the schedule is pure and quick, so one lock around it is all the
sharing there is. The loop feeds it qubot states and token changes, and on its tick the
desk sends the directives in force (again, until obeyed: a put can be lost) and saves
the table to the ledger when it changed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import traffic as t
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.mainframe.ledger import Ledger
from qubot_fleet.nodes.traffic_wire import answer_to_wire, ask_from_wire
from qubot_fleet.traffic.protocol import Report
from qubot_fleet.traffic.schedule import HolderView, TrafficSchedule
from qubot_fleet.world.grid import World

log = logging.getLogger("qubot_fleet.mainframe")

__all__ = ["TrafficDesk"]

DIRECTIVE_PERIOD_S = 0.2  # directives in force are sent again this often
SAVE_PERIOD_S = 0.5  # a changed table is saved at most this often


class TrafficDesk:
    """Thread-safe: `on_request`/`on_table` run on query threads, the rest on the loop."""

    def __init__(
        self,
        keys: Keys,
        ledger: Ledger,
        load_map: Callable[[str | None], World | None],
        rejections: rpc.Rejections,
    ) -> None:
        self.keys = keys
        self.ledger = ledger
        self._load_map = load_map
        self.rejections = rejections
        self._lock = threading.Lock()
        self._floors: dict[str, TrafficSchedule] = {}  # map name -> its schedule
        self._where: dict[str, str] = {}  # qubot -> the map it reported
        self._restored: dict[str, list[HolderView]] = {}
        self._alive: set[str] = set()
        self._started = time.monotonic_ns()
        self._next_directives = 0.0
        self._next_save = 0.0
        self._ask_ns: deque[int] = deque(maxlen=4096)  # the latest asks' service times
        for row in ledger.load_traffic():
            self._restored.setdefault(row.world, []).append(_view(row))
            self._where[row.qubot] = row.world

    # -- the loop's side ----------------------------------------------------------------
    def _floor(self, world: str | None) -> TrafficSchedule | None:
        if world is None:
            return None
        floor = self._floors.get(world)
        if floor is None:
            grid = self._load_map(world)
            if grid is None:
                return None
            floor = self._floors[world] = TrafficSchedule(grid)
            rows = self._restored.pop(world, [])
            if rows:
                floor.restore(rows, self._alive, time.monotonic_ns())
                log.info(
                    "traffic on %s: %d rows from the ledger, granting after every live qubot reports", world, len(rows)
                )
        return floor

    def on_state(self, st: m.QubotState) -> None:
        floor_name = st.world
        with self._lock:
            floor = self._floor(floor_name)
            if floor is None or st.traffic is None or st.boot_ns is None or floor_name is None:
                return
            self._where[st.id] = floor_name
            goal = (int(st.goal[0]), int(st.goal[1])) if st.goal is not None else None
            floor.report(
                Report(
                    st.id,
                    st.boot_ns,
                    st.traffic.report,
                    (int(st.cell[0]), int(st.cell[1])),
                    tuple((int(c[0]), int(c[1])) for c in st.traffic.granted),
                    st.status,
                    goal,
                    goal is not None and st.status == "busy",
                ),
                time.monotonic_ns(),
            )

    def on_token(self, qubot: str, alive: bool) -> None:
        with self._lock:
            if alive:
                self._alive.add(qubot)
            else:
                self._alive.discard(qubot)
            world = self._where.get(qubot)
            floor = self._floors.get(world) if world is not None else None
            if floor is not None:
                floor.liveliness(qubot, alive, time.monotonic_ns())

    def tick(self, session: Any) -> None:
        now = time.monotonic()
        if now < self._next_directives:
            return
        self._next_directives = now + DIRECTIVE_PERIOD_S
        with self._lock:
            out = [d for floor in self._floors.values() for d in floor.directives(time.monotonic_ns())]
            dirty = now >= self._next_save and any(f.dirty for f in self._floors.values())
            rows = self._rows() if dirty else []
            if dirty:
                self._next_save = now + SAVE_PERIOD_S
                for f in self._floors.values():
                    f.dirty = False
        for qubot, cell, group in out:
            try:
                rpc.publish(
                    session, self.keys.qubot_traffic(qubot), t.TrafficDirective(qubot=qubot, cell=cell, group=group)
                )
            except Exception as exc:  # a closing session; the directive goes again next time
                log.debug("directive to %s not sent: %s", qubot, exc)
        if dirty:
            try:
                self.ledger.save_traffic(rows)
            except Exception as exc:  # a full disk: the table is still in memory and saved later
                self.rejections.add("traffic-save", "ledger", f"{type(exc).__name__}: {exc}")

    # -- the query threads' side -------------------------------------------------------------
    def on_request(self, req: rpc.Request[t.TrafficRequest]) -> t.TrafficReply:
        body = req.body
        if body is None:
            raise rpc.RequestError("empty", "the traffic query carries no TrafficRequest")
        t0 = time.perf_counter_ns()
        with self._lock:
            floor = self._floor(body.world)
            if floor is None:
                raise rpc.RequestError("unknown-map", f"no traffic schedule for map {body.world!r}")
            self._where[body.qubot] = body.world or ""
            answer = floor.ask(ask_from_wire(body), time.monotonic_ns())
            self._ask_ns.append(time.perf_counter_ns() - t0)
        return answer_to_wire(answer)

    def on_table(self, req: rpc.Request[Any]) -> t.TrafficTable:
        unknown = sorted(set(req.parameters) - {"clear"})
        if unknown:
            raise rpc.RequestError(
                "bad-parameter", f"unknown selector parameter(s): {', '.join(unknown)} (known: clear)"
            )
        target = req.parameters.get("clear")
        with self._lock:
            if target is not None:
                floor = self._floors.get(self._where.get(target, ""))
                refusal = f"{target} holds no cells" if floor is None else floor.clear(target)
                if refusal is not None:
                    raise rpc.RequestError("not-cleared", refusal)
                log.info("traffic: %s's cells cleared by an operator", target)
            return t.TrafficTable(holders=self._rows(), counts=self._counts_and_times(), cleared=target)

    # -- views ----------------------------------------------------------------------------
    def _rows(self) -> list[t.TrafficHolder]:
        rows = [_holder(world, v) for world, floor in sorted(self._floors.items()) for v in floor.table()]
        # floors nobody has reported on yet: their rows as the ledger had them
        rows += [_holder(world, v) for world, views in self._restored.items() for v in views]
        return rows

    def _counts(self) -> dict[str, int]:
        total: dict[str, int] = {}
        for floor in self._floors.values():
            for k, v in floor.counts.items():
                total[k] = total.get(k, 0) + v
        return total

    def _counts_and_times(self) -> dict[str, int]:
        """The counters, and how long the latest asks took under the lock (decoded to answered)."""
        out = self._counts()
        if self._ask_ns:
            times = sorted(self._ask_ns)
            out["ask_us_p50"] = times[len(times) // 2] // 1000
            out["ask_us_p99"] = times[min(len(times) - 1, len(times) * 99 // 100)] // 1000
        return out

    def summary(self) -> dict[str, int]:
        with self._lock:
            return self._counts_and_times()


def _holder(world: str, v: HolderView) -> t.TrafficHolder:
    return t.TrafficHolder(
        qubot=v.qubot,
        world=world,
        boot_ns=v.boot_ns,
        report=v.report,
        cell=v.cell,
        granted=list(v.granted),
        status=v.status,
        waiting_for=v.waiting_for,
        wait_cell=v.wait_cell,
        directive=v.directive,
        confirmed=v.confirmed,
    )


def _view(row: t.TrafficHolder) -> HolderView:
    cell = (int(row.cell[0]), int(row.cell[1]))
    granted = tuple((int(c[0]), int(c[1])) for c in row.granted)
    return HolderView(row.qubot, row.boot_ns, row.report, cell, granted, "gone", None, None, None, False)
