"""What the task and status commands share: a short-lived zenoh client of the mainframe.

It speaks only the wire contract (messages + mesh), never the mainframe's internals,
exactly as a program in another language would. Every failure a user can cause or meet
(no router, no mainframe, a refused request) becomes one `CliError` line, exit code 2.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from pydantic import BaseModel

from qubot_fleet.cli import CliError

T = TypeVar("T", bound=BaseModel)


class Refused(CliError):
    """The mainframe answered with an error reply; `error` is its code (e.g. `cannot-run`)."""

    def __init__(self, error: str, text: str) -> None:
        super().__init__(text)
        self.error = error


def add_client_arguments(parser: argparse.ArgumentParser, json_help: str = "print JSON instead of a table") -> None:
    """--fleet, --timeout, --json and the mesh flags (client mode by default)."""
    from qubot_fleet.mesh.session import add_mesh_arguments

    parser.add_argument("--fleet", default="default", help="fleet name (default: default)")
    parser.add_argument(
        "--timeout",
        type=float,
        default=3.0,
        metavar="S",
        help="give up when the mainframe does not answer within S seconds (default: 3)",
    )
    parser.add_argument("--json", action="store_true", help=json_help)
    add_mesh_arguments(parser, default_mode="client")


def print_json(obj: Any) -> None:
    """One JSON object on one line (JSON lines for streams)."""
    if isinstance(obj, BaseModel):
        sys.stdout.write(obj.model_dump_json() + "\n")
    else:
        sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def task_request(kind: str, params: dict[str, Any], request_id: str | None = None, **task: Any) -> Any:
    """A TaskRequest from command-line values (a random request id unless one is given);
    one CliError line naming the bad field otherwise."""
    import uuid

    from pydantic import ValidationError

    from qubot_fleet.contract.messages import TaskRequest, describe_validation_error
    from qubot_fleet.contract.tasks import BadParams, parse_params

    try:
        return TaskRequest(
            request_id=request_id or f"cli-{uuid.uuid4().hex[:16]}",
            kind=kind,
            params=parse_params(kind, params),
            **task,
        )
    except BadParams as exc:
        raise CliError(str(exc)) from None
    except ValidationError as exc:
        raise CliError(describe_validation_error(exc)) from None


class FleetClient:
    """A zenoh session plus the mainframe's queries; use as a context manager."""

    def __init__(self, args: argparse.Namespace) -> None:
        from qubot_fleet.contract.keys import BadKey, Keys

        try:
            self.keys = Keys(args.fleet)
        except BadKey as exc:
            raise CliError(str(exc)) from None
        if not 0 < args.timeout <= 3600:
            raise CliError(f"--timeout must be in (0, 3600] seconds, got {args.timeout:g}")
        self.timeout = float(args.timeout)
        self._args = args
        self.session: Any = None

    def __enter__(self) -> FleetClient:
        from qubot_fleet.mesh.session import MeshConfigError, NoRouter, describe, open_session, options_from_args

        opts = options_from_args(self._args)
        try:
            self.session = open_session(opts)
        except NoRouter as exc:
            raise CliError(f"cannot join the mesh: {exc}") from None
        except (FileNotFoundError, MeshConfigError) as exc:
            raise CliError(str(exc)) from None
        except Exception as exc:  # zenoh.ZError: no router to connect to, bad endpoint
            reason = (str(exc).splitlines() or [type(exc).__name__])[0].split("  at ")[0].strip()
            raise CliError(f"cannot join the mesh ({describe(opts)}): {reason}") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self.session is not None:
            self.session.close()

    # ---- queries -----------------------------------------------------------------------

    def call(self, selector: str, model: type[T], body: BaseModel | None = None) -> T:
        """One answer from the mainframe, retried until `timeout` (a freshly opened session
        may not know the mainframe's queryables yet; every query here is idempotent)."""
        from qubot_fleet.mesh import rpc

        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            try:
                return rpc.call(self.session, selector, model, body, timeout=max(left, 0.1))
            except rpc.RequestError as exc:
                detail = f": {exc.detail}" if exc.detail not in (None, "") else ""
                raise Refused(exc.error, f"the mainframe refused ({exc.error}){detail}") from None
            except rpc.NoReply:
                if time.monotonic() + 0.2 >= deadline:
                    raise CliError(
                        f"no mainframe for fleet {self.keys.fleet!r} answered within {self.timeout:g} s "
                        f"(is `qubot-fleet mainframe` running on this mesh?)"
                    ) from None
                time.sleep(0.2)

    def submit(self, request: BaseModel) -> Any:
        from qubot_fleet.contract.messages import TaskRecord

        return self.call(self.keys.mainframe_submit, TaskRecord, request)

    def list(self, state: str | None = None, limit: int | None = None) -> Any:
        from qubot_fleet.contract.messages import TaskList

        params = [f"state={state}"] if state else []
        params += [f"limit={limit}"] if limit else []
        return self.call(self.keys.mainframe_tasks + ("?" + ";".join(params) if params else ""), TaskList)

    def get(self, task_id: str) -> Any:
        from qubot_fleet.contract.messages import TaskRecord

        return self.call(self.keys.mainframe_task(self.check_task_id(task_id)), TaskRecord)

    def cancel(self, task_id: str) -> Any:
        from qubot_fleet.contract.messages import TaskRecord

        return self.call(self.keys.mainframe_cancel(self.check_task_id(task_id)), TaskRecord)

    @staticmethod
    def check_task_id(task_id: str) -> str:
        from qubot_fleet.contract.keys import BadKey, check_id

        try:
            return check_id(task_id, "task id")
        except BadKey as exc:
            raise CliError(str(exc)) from None

    # ---- streams -----------------------------------------------------------------------

    def subscribe(self, key: str, model: type[T]) -> Stream[T]:
        return Stream(self.session, key, model)

    def watch_task(
        self, task_id: str, on_change: Callable[[Any], None], timeout: float | None = None, until: float | None = None
    ) -> Any:
        """Follow one task until it is final (its record on `task/<id>`, polled as well, so
        a lost sample only delays the news); returns the final record.  Past `timeout`
        seconds a task not final is a CliError; past `until` seconds the watch just ends
        and returns the task's record as it is then."""
        from qubot_fleet.contract.messages import FINAL_STATES, TaskRecord

        deadline = None if timeout is None else time.monotonic() + timeout
        end = None if until is None else time.monotonic() + until
        with self.subscribe(self.keys.task(task_id), TaskRecord) as stream:
            last = self.get(task_id)  # after subscribing: nothing falls in between
            on_change(last)
            next_poll = time.monotonic() + 1.0
            while last.state not in FINAL_STATES:
                if deadline is not None and time.monotonic() > deadline:
                    raise CliError(f"{task_id} still {last.state} after {timeout:g} s")
                if end is not None and time.monotonic() > end:
                    return last
                rec = stream.next(0.2)
                if rec is None and time.monotonic() >= next_poll:
                    rec, next_poll = self.get(task_id), time.monotonic() + 1.0
                if rec is not None and (rec.updated_ns, len(rec.history)) > (last.updated_ns, len(last.history)):
                    last = rec
                    on_change(rec)
            return last


class Stream(Iterator[T]):
    """Samples of one key expression, decoded; undecodable ones are skipped (and counted)."""

    def __init__(self, session: Any, key: str, model: type[T]) -> None:
        from qubot_fleet.contract.codec import to_bytes

        self._queue: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._model = model
        self.bad = 0
        self._sub = session.declare_subscriber(key, lambda s: self._queue.put((str(s.key_expr), to_bytes(s.payload))))

    def next(self, timeout: float) -> T | None:
        from qubot_fleet.contract.codec import DecodeError, decode

        try:
            _key, raw = self._queue.get(timeout=timeout)
        except queue.Empty:
            return None
        try:
            return decode(raw, self._model)
        except DecodeError:
            self.bad += 1
            return None

    def __next__(self) -> T:
        while True:
            item = self.next(0.5)
            if item is not None:
                return item

    def __enter__(self) -> Stream[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._sub.undeclare()
        except Exception:
            pass


# ---- formatting ---------------------------------------------------------------------------


def ago(stamp_ns: int | None, now_ns: int | None = None) -> str:
    if not stamp_ns:
        return "-"
    now_ns = now_ns or time.time_ns()
    s = max(0.0, (now_ns - stamp_ns) / 1e9)
    if s < 60:
        return f"{s:.1f}s ago"
    if s < 3600:
        return f"{s / 60:.0f}m ago"
    return f"{s / 3600:.1f}h ago"


def short(value: Any, limit: int = 48) -> str:
    if isinstance(value, BaseModel):  # a task's params
        value = value.model_dump(mode="json")
    if value in (None, {}, []):
        return "-"
    text = json.dumps(value, separators=(",", ":")) if not isinstance(value, str) else value
    return text if len(text) <= limit else text[: limit - 1] + "…"


def outcome(rec: Any) -> str:
    """The record's result or error in the words of its kind (`contract.tasks.result_summary`)."""
    from qubot_fleet.contract.tasks import result_summary

    return result_summary(rec.kind, rec.result, rec.error)


def progress_text(detail: dict[str, Any] | None) -> str:
    """A qubot's progress event in a few words: moves done/left, episodes done of all.

    Reads the contract's progress fields when a qubot sends them
    (`moves_done`, `moves_left`, `episodes_done`, `episodes`) and today's navigate/learn
    details (`moves`, `episode`); anything else is shown as it is."""
    d = detail or {}
    parts = []
    moves = d.get("moves_done", d.get("moves"))
    if moves is not None:
        parts.append(f"{moves} moves done" + (f", {d['moves_left']} left" if d.get("moves_left") is not None else ""))
    episodes = d.get("episodes_done", d.get("episode"))
    if episodes is not None:
        parts.append(f"episode {episodes}" + (f" of {d['episodes']}" if d.get("episodes") is not None else ""))
    return ", ".join(parts) or short(d, 80)


def record_line(rec: Any) -> str:
    """A task in one line: id, state, kind, where, attempts, and its outcome in words."""
    where = f" on {rec.qubot}" if rec.qubot else ""
    said = outcome(rec)
    tail = f" error: {said}" if rec.error else (f" result: {said}" if said else "")
    return f"{rec.task_id} {rec.state}{where} {rec.kind} {short(rec.params, 60)} priority {rec.priority} attempts {rec.attempts}{tail}"
