"""The mainframe process: thin zenoh code around the dispatcher, the ledger and the recorder.

One loop thread owns the dispatcher and the ledger. Everything that arrives (queries,
samples, liveliness changes, the outcome of the mainframe's own queries) is put in one
inbox (`inbox.py`: qubot states in a later lane, so a query never waits behind them),
as a typed event (`events.py`), by zenoh's callbacks or the query servers' threads, and
handled there, so the dispatcher needs no locks and never waits on the network. The
mainframe's own queries (bids, assignments) run on a small thread pool and report back
through the same inbox. Records are saved to the ledger before they are published or
answered.
"""

from __future__ import annotations

import functools
import logging
import queue
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode, to_bytes
from qubot_fleet.contract.keys import BadKey, Keys, parse_key
from qubot_fleet.contract.traffic import TrafficRequest
from qubot_fleet.dispatch import task_ids
from qubot_fleet.dispatch.actions import Action, Note, PublishRecord, QueryBids, SendAssignment
from qubot_fleet.dispatch.admission import Refusal, refusal
from qubot_fleet.dispatch.dispatcher import Dispatcher, RequestConflict, UnknownTask
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.mainframe.commits import Commits
from qubot_fleet.nodes.mainframe.events import (
    AnyQuery,
    AssignOutcome,
    BidsCollected,
    CancelTask,
    Event,
    GetTask,
    ListTasks,
    QubotStateSample,
    Query,
    Submit,
    TaskEventSample,
    TokenChange,
)
from qubot_fleet.nodes.mainframe.inbox import Inbox
from qubot_fleet.nodes.mainframe.ledger import SCHEMA_VERSION, Ledger
from qubot_fleet.nodes.mainframe.maps import Maps
from qubot_fleet.nodes.mainframe.options import MainframeOptions
from qubot_fleet.nodes.mainframe.outbound import Outbound
from qubot_fleet.nodes.mainframe.queries import TaskQueries
from qubot_fleet.nodes.mainframe.traffic import TrafficDesk

log = logging.getLogger("qubot_fleet.mainframe")

STATES = m.TASK_STATES
_LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


@functools.lru_cache(maxsize=16384)
def _sender(key: str) -> str | None:
    """The qubot a state or event key names: parsed once per key, not once per sample
    (every qubot sends 10 states a second on the same key); BadKey is not cached."""
    return parse_key(key).qubot


class Mainframe:
    """Serve one fleet on an open session until `run` is told to stop; then `close`."""

    def __init__(self, session: Any, opts: MainframeOptions, recorder: Any = None) -> None:
        self.session = session
        self.opts = opts
        self.keys = Keys(opts.fleet)
        self.recorder = recorder
        self.rejections = rpc.Rejections(log)
        self.ledger = Ledger(opts.db)
        self.dispatcher = Dispatcher(replace(opts.dispatch, epoch=self.ledger.epoch))
        if self.ledger.migrated_from is not None:
            log.info(
                "ledger %s: migrated from schema %d to %d (the old file is kept as %s)",
                opts.db,
                self.ledger.migrated_from,
                SCHEMA_VERSION,
                self.ledger.backup,
            )
        log.info(
            "ledger %s: epoch %s (task ids %s, ...)", opts.db, self.ledger.epoch, task_ids.mint(1, self.ledger.epoch)
        )
        self.commits = Commits(self.ledger)
        self.dispatcher.archive = self.commits  # final records leave memory; the ledger has them
        self._events: Inbox[Event] = Inbox(slow=(QubotStateSample,))  # queries never wait behind states
        self._outbound = Outbound(
            session,
            self.keys,
            self.rejections,
            self._events.put,
            opts.assign_timeout_s,
            self._observe if recorder is not None else None,
        )
        self._seq = 0
        self._closed = False
        self.queries = TaskQueries(self._events, opts.reply_timeout_s)
        self._servers: list[rpc.QueryServer] = []
        self._subs: list[Any] = []
        self._token: Any = None
        self._map = Maps(opts.world)  # the maps qubots announce, by name
        self.traffic = TrafficDesk(self.keys, self.ledger, self._map, self.rejections)
        self._execute(self.dispatcher.restore(self.ledger.load(), m.now_ns()))
        restored = self.dispatcher.counts()
        if restored:
            log.info("ledger %s: resumed %s", opts.db, ", ".join(f"{n} {s}" for s, n in sorted(restored.items())))

    # ---- zenoh wiring -----------------------------------------------------------------

    def start(self) -> None:
        k, s = self.keys, self.session
        observe = self._observe if self.recorder is not None else None
        self._servers = [
            rpc.QueryServer(s, k.mainframe_submit, self.queries.on_submit, m.TaskRequest, self.rejections, observe),
            rpc.QueryServer(s, k.mainframe_tasks, self.queries.on_list, None, self.rejections, observe),
            rpc.QueryServer(s, k.all_task_queries, self.queries.on_get, None, self.rejections, observe),
            rpc.QueryServer(s, k.all_cancels, self.queries.on_cancel, None, self.rejections, observe),
            rpc.QueryServer(s, k.mainframe_traffic, self.traffic.on_request, TrafficRequest, self.rejections, observe),
            rpc.QueryServer(s, k.mainframe_traffic_table, self.traffic.on_table, None, self.rejections, observe),
        ]
        put = self._events.put
        self._subs = [
            s.declare_subscriber(k.all_events, lambda x: put(TaskEventSample(str(x.key_expr), to_bytes(x.payload)))),
            s.declare_subscriber(k.all_states, lambda x: put(QubotStateSample(str(x.key_expr), to_bytes(x.payload)))),
            s.liveliness().declare_subscriber(
                k.all_qubot_tokens,
                lambda x: put(TokenChange(str(x.key_expr), alive="DELETE" not in str(x.kind).upper())),
                history=True,
            ),
        ]
        self._token = s.liveliness().declare_token(k.mainframe_token)

    def run(self, stop: Any, ready: Callable[[], None] | None = None) -> None:
        """The loop: handle what arrived, tick the dispatcher, publish MainframeState."""
        self.start()
        if ready is not None:
            ready()
        self._look_at_link()  # whether this session has a router to lose
        next_state = time.monotonic()
        while not stop.is_set():
            try:
                event: Event | None = self._events.get(timeout=0.05)
            except queue.Empty:
                event = None
            if event is not None:
                self._take_in(event)
            self._publish(self.commits.retry(time.monotonic()))
            if self.dispatcher.links.waiting:  # tokens gone: the link is part of the judgement
                self._look_at_link()
            self._execute(self.dispatcher.tick(m.now_ns()))
            self.traffic.tick(self.session)
            if time.monotonic() >= next_state:
                next_state = time.monotonic() + self.opts.state_period_s
                self._look_at_link()
                self._publish_state()

    def close(self) -> None:
        """Stop serving: token first (others see the mainframe go), then the servers and
        subscriptions, the mainframe's own queries, and last the ledger."""
        if self._closed:
            return
        self._closed = self.queries.closed = True
        if self._token is not None:
            self._token.undeclare()
        self._refuse_waiting()  # handlers blocked on the loop get an answer now
        for server in self._servers:
            server.close()
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # already gone with its session
                pass
        self._outbound.close()
        self._refuse_waiting()
        self.commits.retry(float("inf"))  # a last try for what a full disk held back
        if self.commits.backlog:
            log.error("ledger: %d record(s) could not be committed (%s)", self.commits.backlog, self.commits.blocked)
        self.ledger.close()

    def _refuse_waiting(self) -> None:
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                return
            if isinstance(event, Query) and not event.reply.done():
                event.reply.set_exception(rpc.RequestError("shutting-down", "the mainframe is stopping"))

    def _observe(self, key: str, request: bytes, reply: bytes, ok: bool) -> None:
        try:
            self.recorder.record_exchange(key, request, reply, ok, m.now_ns())
        except Exception:
            log.exception("recorder refused an exchange on %s", key)

    # ---- the loop's handlers --------------------------------------------------------------

    def _take_in(self, event: Event) -> None:
        """`event` and what was already waiting behind it in its lane (`Inbox.behind`),
        with the dispatcher's rounds held until all are in: a burst of submits (or of
        tokens) is priced in one batch round by the loop's tick right after, and nothing
        that arrives meanwhile delays that round."""
        self.dispatcher.hold_rounds = True
        try:
            for one in (event, *self._events.behind(event)):
                self._handle_isolated(one)
        finally:
            self.dispatcher.hold_rounds = False

    def _handle_isolated(self, event: Event) -> None:
        """One event, whatever it holds: a failure is counted and logged in one line with
        its key, and the loop goes on serving (one message must not stop it)."""
        try:
            self._handle(event)
        except Exception as exc:
            key = getattr(event, "key", None) or type(event).__name__
            self.rejections.add("handler-failed", key, f"{type(exc).__name__}: {exc}")
            log.debug("handler for %s failed", key, exc_info=True)

    def _handle(self, event: Event) -> None:
        now, d = m.now_ns(), self.dispatcher
        match event:
            case Submit() | ListTasks() | GetTask() | CancelTask():
                self._answer(event, now)
            case TaskEventSample(key, payload):
                ev = self._decode(key, payload, m.TaskEvent, "bad-event")
                if ev is not None:
                    self._execute(d.task_event(ev, now))
            case QubotStateSample(key, payload):
                st = self._decode(key, payload, m.QubotState, "bad-state")
                if st is not None:
                    self.traffic.on_state(st)
                    self._execute(d.qubot_state(st, now))
            case TokenChange(key, alive):
                try:
                    qubot = parse_key(key).qubot
                except BadKey as exc:
                    self.rejections.add("bad-token", key, str(exc))
                    return
                if qubot is None:
                    self.rejections.add("bad-token", key, "the token names no qubot")
                    return
                self.traffic.on_token(qubot, alive)
                self._execute(d.qubot_appeared(qubot, now) if alive else d.token_gone(qubot, now))
            case BidsCollected(auction, bids):
                self._execute(d.bids_collected(auction, list(bids), now))
            case AssignOutcome(qubot, assignment, ack, error):
                self._execute(d.assign_result(qubot, assignment, ack, error, now))

    def _answer(self, query: AnyQuery, now: int) -> None:
        """A client's query, answered on its Future; never left hanging, even on a bug."""
        d = self.dispatcher
        try:
            match query:
                case Submit(request=request):
                    self._refuse_if_blocked()
                    refused = self._admission(request)
                    if refused is not None:
                        log.info("refused %s request %s: %s", request.kind, request.request_id, refused.text)
                        query.reply.set_exception(rpc.RequestError(refused.code, refused.text))
                        return
                    rec, created, actions = d.submit(request, now)  # rounds are held (_take_in): not priced yet
                    self._execute(actions)
                    if created and self.commits.unsaved(rec.task_id) is not None:
                        self._withdraw_unsaved(rec.task_id, now)
                        self._refuse_if_blocked()
                    if not created:
                        log.info("%s: repeated request %s answered with the existing task", rec.task_id, rec.request_id)
                    query.reply.set_result(rec.model_copy(deep=True))
                case ListTasks(state=state, limit=limit):
                    latest = self.commits.latest(state, limit)  # saved before published: the ledger is current
                    query.reply.set_result(m.TaskList(tasks=latest, stamp_ns=now))
                case GetTask(task_id=task_id):
                    query.reply.set_result(d.get(self._full_id(task_id)).model_copy(deep=True))
                case CancelTask(task_id=task_id):
                    rec, actions = d.cancel(self._full_id(task_id), now)
                    self._execute(actions)
                    query.reply.set_result(rec.model_copy(deep=True))
        except UnknownTask as exc:
            query.reply.set_exception(rpc.RequestError("unknown-task", f"no task {exc.args[0]!r}"))
        except RequestConflict as exc:
            query.reply.set_exception(rpc.RequestError("request-id-reused", str(exc)))
        except rpc.RequestError as exc:  # a refusal with its cause (the ledger cannot commit)
            query.reply.set_exception(exc)
        except Exception as exc:  # never leave a client hanging on a bug
            log.exception("%s failed", type(query).__name__)
            query.reply.set_exception(rpc.RequestError("internal", str(exc)))

    def _full_id(self, task_id: str) -> str:
        """A short id (`t0001`) names this ledger's task when no task has the plain id."""
        full = task_ids.in_epoch(task_id, self.ledger.epoch)
        if full is None:
            return task_id
        try:
            self.dispatcher.get(task_id)
        except UnknownTask:
            return full
        return task_id

    def _admission(self, request: m.TaskRequest) -> Refusal | None:
        """Why the request cannot run now (admission.py), checked against what the fleet
        announced; a repeated request id goes to the dispatcher, which knows it."""
        d = self.dispatcher
        if d.knows_request(request.request_id):
            return None
        alive = {q for q, v in d.qubots.items() if v.alive}
        worlds = {q: self._map(v.state.world) for q, v in d.qubots.items() if v.state is not None}
        cells = {q: tuple(v.state.cell) for q, v in d.qubots.items() if v.state is not None}
        return refusal(request, alive, worlds, cells, self.opts.world)  # type: ignore[arg-type]

    def _look_at_link(self) -> None:
        """Tell the dispatcher whether this session has a router now: tokens that go while
        it has none say nothing about the qubots (the rule is the dispatcher's, links.py)."""
        try:
            routers = list(self.session.info.routers_zid())
        except Exception:  # a session without info (tests' fakes): the link counts as up
            return
        self.dispatcher.router_link(bool(routers))

    def _withdraw_unsaved(self, task_id: str, now: int) -> None:
        """The commit of a new task failed: its submit is refused, so it must never run.
        It is canceled before any round has priced it (its record says so once the
        ledger can commit again; a new request id submits it anew)."""
        _, actions = self.dispatcher.cancel(task_id, now)
        self._execute(actions)
        log.warning("%s: refused (the ledger cannot commit it); canceled before it ran", task_id)

    def _refuse_if_blocked(self) -> None:
        """No new submit while the ledger cannot commit: it could not be kept (a retry of
        the same request_id later returns the task, if this one was taken in memory)."""
        if self.commits.blocked is not None:
            raise rpc.RequestError("ledger-full", f"the ledger cannot commit: {self.commits.blocked}")

    def _decode(self, key: str, raw: bytes, model: type[Any], reason: str) -> Any:
        try:
            msg = decode(raw, model)
            sender = _sender(key)
        except (DecodeError, BadKey) as exc:
            self.rejections.add(reason, key, str(exc))
            return None
        named = msg.id if isinstance(msg, m.QubotState) else getattr(msg, "qubot", None)  # no pydantic miss per state
        if named != sender:
            self.rejections.add(reason, key, f"names qubot {named!r} on {sender!r}'s key")
            return None
        return msg

    # ---- carrying out the dispatcher's actions ---------------------------------------------

    def _execute(self, actions: list[Action]) -> None:
        records = [a.record for a in actions if isinstance(a, PublishRecord)]
        if records:
            self._publish(self.commits.save(records, time.monotonic()))  # committed before anyone hears of it
        for action in actions:
            if isinstance(action, (QueryBids, SendAssignment)):
                if not self._closed:
                    self._outbound.send(action)
            elif isinstance(action, Note):
                log.log(_LEVELS.get(action.level, logging.INFO), "%s", action.text)

    def _publish(self, records: list[m.TaskRecord]) -> None:
        """Records the ledger has committed: logged, then put on `task/<id>`."""
        for rec in records:
            log.info(
                "%s %s%s (attempt %d)%s",
                rec.task_id,
                rec.state,
                f" on {rec.qubot}" if rec.qubot else "",
                rec.attempts,
                f": {rec.history[-1].note}" if rec.history and rec.history[-1].note else "",
            )
            rpc.publish(self.session, self.keys.task(rec.task_id), rec)

    # ---- the heartbeat -----------------------------------------------------------------------

    def state(self) -> m.MainframeState:
        d = self.dispatcher
        rejected = self.rejections.snapshot()
        for counted in ("stale-event", "round-failed", "bad-result"):  # the dispatcher's own counts of bad input
            if d.stats.get(counted):
                rejected[counted] = d.stats[counted]
        recorder: dict[str, Any] = {}
        if self.recorder is not None:
            try:
                recorder = dict(self.recorder.stats())
            except Exception as exc:
                recorder = {"error": str(exc)}
        return m.MainframeState(
            seq=self._seq,
            stamp_ns=m.now_ns(),
            fleet=self.opts.fleet,
            tasks={s: d.counts().get(s, 0) for s in STATES},
            qubots=sorted(q for q, v in d.qubots.items() if v.alive),
            recorder=recorder,
            recording=recorder.get("path") if isinstance(recorder.get("path"), str) else None,
            rejected=rejected,
            ledger=self.commits.status(),
            benched=d.benched(m.now_ns()),
            traffic=self.traffic.summary(),
        )

    def _publish_state(self) -> None:
        rpc.publish(self.session, self.keys.mainframe_state, self.state())
        self._seq += 1
