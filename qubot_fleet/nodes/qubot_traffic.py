"""A qubot's wires to the traffic schedule: its asks as queries, its directives as samples.

Why apart from the qubot node: the node moves many kinds of message; this is the one
that the robot's every step waits on, with its own timeout and its own inbox, and the
rules it serves are the pure `robot.traffic.TrafficClient`'s.
"""

from __future__ import annotations

import logging
import queue
import time
from collections.abc import Callable
from typing import Any

from qubot_fleet.contract import traffic as t
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import NoReply, Rejections, RequestError, call
from qubot_fleet.nodes.traffic_wire import answer_from_wire, ask_to_wire
from qubot_fleet.traffic.protocol import Answer, Ask
from qubot_fleet.world.grid import Cell

log = logging.getLogger("qubot_fleet.qubot")

__all__ = ["TRAFFIC_TIMEOUT_S", "TrafficLink"]

TRAFFIC_TIMEOUT_S = 0.3  # a grant not answered in this long is no grant: the qubot waits a tick
BACKOFF_S = 1.0  # after a query with no reply, the next this much later (no grant meanwhile)


class TrafficLink:
    """`ask` for the client (on the tick thread), `on_directive` for zenoh, `take` to drain."""

    def __init__(self, qubot_id: str, world: str, keys: Keys, rejections: Rejections) -> None:
        self.qubot_id, self.world, self.keys, self.rejections = qubot_id, world, keys, rejections
        self.session: Any = None  # the node's session while it runs
        self._quiet_until = 0.0  # no query before this (monotonic): the schedule did not answer
        self._directives: queue.Queue[bytes] = queue.Queue(maxsize=100)

    def ask(self, ask: Ask) -> Answer | None:
        """One traffic query; None when the schedule does not answer (no grant, then)."""
        if self.session is None or time.monotonic() < self._quiet_until:
            return None  # while the schedule is unreachable the tick must not stall on it:
            # its progress heartbeats keep the mainframe from withdrawing the task
        req = ask_to_wire(ask).model_copy(update={"world": self.world})
        try:
            reply = call(self.session, self.keys.mainframe_traffic, t.TrafficReply, req, timeout=TRAFFIC_TIMEOUT_S)
        except (NoReply, RequestError) as exc:
            self._quiet_until = time.monotonic() + BACKOFF_S
            self.rejections.add("traffic-no-reply", self.keys.mainframe_traffic, str(exc))
            return None
        return answer_from_wire(reply)

    def on_directive(self, sample: Any) -> None:
        """Zenoh callback: only hand the directive over (decoded on the tick thread)."""
        try:
            self._directives.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            self.rejections.add("inbox-full", str(sample.key_expr), "traffic directive dropped")

    def take(self, offer: Callable[[Cell], None]) -> None:
        """The directives that arrived, decoded; each valid one for this qubot is offered."""
        while True:
            try:
                raw = self._directives.get_nowait()
            except queue.Empty:
                return
            try:
                d = decode(raw, t.TrafficDirective)
            except DecodeError as exc:
                self.rejections.add(exc.reason, self.keys.qubot_traffic(self.qubot_id), str(exc))
                continue
            if d.qubot == self.qubot_id:
                offer((int(d.cell[0]), int(d.cell[1])))
