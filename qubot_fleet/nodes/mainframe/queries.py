"""The task queries clients send the mainframe: checked on the server thread, handed
to the loop, their answer awaited.

Why apart from the node (`node.py`): these run on QueryServer threads and only talk
to the loop through the inbox and a Future each; the loop answers them (`_answer`).
"""

from __future__ import annotations

import concurrent.futures as cf
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import MAX_PAYLOAD, encode
from qubot_fleet.contract.keys import parse_key
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.mainframe.events import AnyQuery, CancelTask, Event, GetTask, ListTasks, Submit
from qubot_fleet.nodes.mainframe.inbox import Inbox

LIST_LIMIT = 500


def fit_listing(listing: m.TaskList) -> m.TaskList:
    """Keep a TaskList under the contract's payload limit: drop histories first (`task show`
    has them), then the oldest tasks."""
    if len(encode(listing)) <= MAX_PAYLOAD:
        return listing
    tasks = [t.model_copy(update={"history": t.history[:1]}) for t in listing.tasks]
    while tasks and len(encode(m.TaskList(tasks=tasks, stamp_ns=listing.stamp_ns))) > MAX_PAYLOAD:
        tasks = tasks[len(tasks) // 4 or 1 :]
    return m.TaskList(tasks=tasks, stamp_ns=listing.stamp_ns)


class TaskQueries:
    """submit, list, show and cancel, as a client asks them; `closed` once the node stops."""

    def __init__(self, events: Inbox[Event], reply_timeout_s: float) -> None:
        self.events = events
        self.reply_timeout_s = reply_timeout_s
        self.closed = False

    def ask(self, query: AnyQuery) -> Any:
        """Hand a query to the loop and wait for its answer (this is a server thread)."""
        if self.closed:
            raise rpc.RequestError("shutting-down", "the mainframe is stopping")
        self.events.put(query)
        try:
            return query.reply.result(timeout=self.reply_timeout_s)
        except cf.TimeoutError:
            raise rpc.RequestError("timeout", "the mainframe did not answer in time") from None

    def on_submit(self, req: rpc.Request[m.TaskRequest]) -> m.TaskRecord:
        if req.body is None:
            raise rpc.RequestError("empty", "the submit query carries no TaskRequest")
        return self.ask(Submit(request=req.body, reply=cf.Future()))

    def on_list(self, req: rpc.Request[Any]) -> m.TaskList:
        """`tasks[?state=S][;limit=N]`: the latest N (default 500) tasks, oldest first."""
        state = req.parameters.get("state")
        unknown = sorted(set(req.parameters) - {"state", "limit"})
        if unknown:
            raise rpc.RequestError(
                "bad-parameter", f"unknown selector parameter(s): {', '.join(unknown)} (known: state, limit)"
            )
        if state is not None and state not in m.TASK_STATES:
            raise rpc.RequestError("bad-parameter", f"state={state!r} is not one of {', '.join(m.TASK_STATES)}")
        text = req.parameters.get("limit", str(LIST_LIMIT))
        if not text.isdigit() or not 1 <= int(text) <= 100_000:
            raise rpc.RequestError("bad-parameter", f"limit={text!r} is not a whole number in 1..100000")
        listing: m.TaskList = self.ask(ListTasks(state=state, limit=int(text), reply=cf.Future()))
        return fit_listing(listing)

    def _task_id(self, key: str) -> str:
        parsed = parse_key(key)  # BadKey -> reply_err by the server
        if parsed.task_id is None:
            raise rpc.RequestError("bad-key", f"{key} names no task")
        return parsed.task_id

    def on_get(self, req: rpc.Request[Any]) -> m.TaskRecord:
        return self.ask(GetTask(task_id=self._task_id(req.key), reply=cf.Future()))

    def on_cancel(self, req: rpc.Request[Any]) -> m.TaskRecord:
        return self.ask(CancelTask(task_id=self._task_id(req.key), reply=cf.Future()))
