"""The mainframe's own queries: the auction rounds (one batch bid query per qubot) and the assignments it sends.

They run on thread pools so the loop never waits on the network: rounds on one and
Assignments on another, since rounds run side by side and each holds its thread until its
last bidder has answered or its window has ended, and an Assignment must never queue
behind slow rounds. Each reports back as a typed event on the loop's queue
(`events.BidsCollected`, `events.AssignOutcome`), and every exchange is handed to the
recorder's observer, when there is one.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
from collections.abc import Callable
from typing import Any

import zenoh

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import ENCODING, DecodeError, decode, decode_object, encode, to_bytes
from qubot_fleet.contract.keys import Keys
from qubot_fleet.dispatch.actions import QueryBids, SendAssignment
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.mainframe.events import AssignOutcome, BidsCollected, Event

log = logging.getLogger("qubot_fleet.mainframe")

Observer = Callable[[str, bytes, bytes, bool], None]
ROUND_THREADS = 16  # auction rounds waiting for their bids at once (more wait for a thread)


class Outbound:
    """Carries out QueryBids and SendAssignment actions; `close` waits for what runs."""

    def __init__(
        self,
        session: Any,
        keys: Keys,
        rejections: rpc.Rejections,
        report: Callable[[Event], None],
        assign_timeout_s: float,
        observe: Observer | None = None,
    ) -> None:
        self.session = session
        self.keys = keys
        self.rejections = rejections
        self._report = report
        self._assign_timeout_s = assign_timeout_s
        self._observe = observe
        self._pool = cf.ThreadPoolExecutor(max_workers=8, thread_name_prefix="mainframe-assign")
        self._rounds = cf.ThreadPoolExecutor(max_workers=ROUND_THREADS, thread_name_prefix="mainframe-round")
        self._closed = False

    def send(self, action: QueryBids | SendAssignment) -> None:
        if self._closed:
            return
        try:
            if isinstance(action, QueryBids):
                self._rounds.submit(self._auction, action)
            else:
                self._pool.submit(self._assign, action)
        except RuntimeError:  # the pool is shutting down
            pass

    def close(self) -> None:
        self._closed = True
        self._rounds.shutdown(wait=True, cancel_futures=True)
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _auction(self, a: QueryBids) -> None:
        """Ask every qubot of the round at once (all queries are in flight before any is
        read), each one BidRequest with its share of the tasks, so the round takes one
        window however many qubots and tasks there are."""
        records = {t.task_id: t for t in a.tasks}
        pending = []
        for qubot, task_ids in a.asks:
            key = self.keys.qubot_bids(qubot)
            request = encode(m.BidRequest(auction=a.auction, tasks=[records[t] for t in task_ids]))
            try:
                replies = self.session.get(
                    key, zenoh.handlers.FifoChannel(16), payload=request, encoding=ENCODING, timeout=a.window_s
                )
                pending.append((qubot, key, request, set(task_ids), replies))
            except Exception as exc:
                log.warning("auction %d: cannot ask %s: %s", a.auction, qubot, exc)
        bids: list[m.Bid] = []
        for qubot, key, request, asked, replies in pending:
            for answer in replies:
                bids += self._bids_from(qubot, key, request, answer, asked, a.auction)
        self._report(BidsCollected(a.auction, tuple(bids)))

    def _bids_from(
        self, qubot: str, key: str, request: bytes, answer: Any, asked: set[str], auction: int
    ) -> list[m.Bid]:
        """The Bids of one reply that are this qubot's, for tasks it was asked about."""
        if answer.ok is None:
            raw = to_bytes(answer.err.payload)
            self._record(key, request, raw, False)
            try:
                err = m.ErrorReply.model_validate(decode_object(raw))
            except (DecodeError, ValueError):  # zenoh's own error, e.g. "Timeout": a late reply
                log.info(
                    "auction %d: no bids from %s within the window (%s)",
                    auction,
                    qubot,
                    raw.decode("utf-8", "replace")[:80],
                )
                return []
            self.rejections.add("bid-refused", key, f"{err.error}: {err.detail}")
            return []
        raw = to_bytes(answer.ok.payload)
        self._record(key, request, raw, True)
        try:
            reply = decode(raw, m.Bids)
        except DecodeError as exc:
            self.rejections.add("bad-bid", key, str(exc))
            return []
        if reply.qubot != qubot or reply.auction != auction:
            self.rejections.add("bad-bid", key, f"bids of auction {reply.auction} by {reply.qubot!r} on {qubot}'s key")
            return []
        out = [b for b in reply.bids if b.qubot == qubot and b.task_id in asked]
        if len(out) != len(reply.bids):
            self.rejections.add("bad-bid", key, f"{len(reply.bids) - len(out)} bid(s) not {qubot}'s or not asked")
        return out

    def _assign(self, a: SendAssignment) -> None:
        key = self.keys.qubot_assign(a.qubot)
        request = encode(a.assignment)
        ack: m.Ack | None = None
        error: str | None = None
        try:
            ack = rpc.call(self.session, key, m.Ack, a.assignment, timeout=self._assign_timeout_s)
            self._record(key, request, encode(ack), True)
        except rpc.RequestError as exc:
            error = f"{exc.error}: {exc.detail}"
            self._record(key, request, encode(m.ErrorReply(error=exc.error, detail=exc.detail)), False)
        except rpc.NoReply as exc:
            error = str(exc)
            self._record(key, request, encode(m.ErrorReply(error="no-reply", detail=error)), False)
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
        self._report(AssignOutcome(a.qubot, a.assignment, ack, error))

    def _record(self, key: str, request: bytes, reply: bytes, ok: bool) -> None:
        if self._observe is not None:
            self._observe(key, request, reply, ok)
