"""The live view: the recorder's channels served over the Foxglove WebSocket protocol.

Why on the recorder's context: the SDK's server is one more sink of the channels the
MCAP file is written from, so Foxglove shows live exactly what the file will hold
(scene, task table, log, every qubot's state and sensors). The services submit, cancel
and retry tasks through the mainframe's own query handlers (`Mainframe.queries.on_submit`,
`on_get`, `on_cancel`, the functions the zenoh queryables call), so a task from
Foxglove takes the dispatcher path a task from the CLI takes, is refused for the same
reasons, and is recorded as an exchange the same way. The services exist only when the
operator enabled calls with a token, and every call passes `live_access.guard` first
(nodes/live_access.py says what the view exposes and why).

A submit without a `request_id` gets a fresh one here, so a Service Call panel that
sends the same payload on every click makes a new task each time. With calls enabled, a
point clicked in the 3-D panel (published on `recording.layout.CLICK_TOPIC`) becomes a
navigate task to that cell, submitted the same way; a refusal goes to the Foxglove log,
as a click has no reply. A refused call reaches Foxglove as one sentence: the SDK shows
`<exception class>: <text>`, so the class is named as the sentence's start (`Refused`).
"""

from __future__ import annotations

import json
import logging
import uuid
from typing import Any

from foxglove import MessageSchema, Schema, Service, ServiceRequest, ServiceSchema
from pydantic import BaseModel

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode, encode
from qubot_fleet.contract.schemas import schema_text
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.live_access import LiveAccess, guard
from qubot_fleet.recording.layout import CLICK_TOPIC
from qubot_fleet.recording.live import start_live_server

log = logging.getLogger("qubot_fleet.mainframe")

DEFAULT_PORT = 8765
_TASK_ID_SCHEMA = json.dumps(
    {
        "title": "qubot_fleet.TaskId",
        "type": "object",
        "properties": {"task_id": {"type": "string"}},
        "required": ["task_id"],
    }
).encode()


class Refused(Exception):
    """A service call the mainframe refused; its text ends the sentence the class name starts."""


Refused.__qualname__ = Refused.__name__ = "The mainframe refused the request"


def _sentence(text: str) -> str:
    text = " ".join(str(text).split())
    return text if text.endswith((".", "!", "?")) else text + "."


def _schema(name: str, data: bytes) -> MessageSchema:
    return MessageSchema(encoding="json", schema=Schema(name=name, encoding="jsonschema", data=data))


def _model_schema(model: type[BaseModel]) -> MessageSchema:
    return _schema(f"qubot_fleet.{model.__name__}", schema_text(model).encode())


def _submit_schema() -> MessageSchema:
    """TaskRequest's schema as this service takes it: `request_id` optional (made here when absent)."""
    schema = json.loads(schema_text(m.TaskRequest))
    schema["required"] = [name for name in schema.get("required", []) if name != "request_id"]
    return _schema("qubot_fleet.TaskRequest", json.dumps(schema).encode())


def fresh_request_id(origin: str) -> str:
    return f"{origin}-{uuid.uuid4().hex[:12]}"


def with_request_id(payload: bytes) -> bytes:
    """The submit payload with a fresh `request_id` when it has none (or an empty one)."""
    try:
        value = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return payload  # the decoder says what is wrong with it
    if isinstance(value, dict) and not value.get("request_id"):
        value["request_id"] = fresh_request_id("foxglove")
        return json.dumps(value).encode()
    return payload


def clicked_cell(payload: bytes) -> list[int] | None:
    """The grid cell of a clicked point (geometry_msgs PointStamped as JSON: x = col,
    y = -row, one metre a cell), or None when the payload is not such a point."""
    try:
        value = json.loads(payload)
        x, y = float(value["point"]["x"]), float(value["point"]["y"])
    except (ValueError, UnicodeDecodeError, KeyError, TypeError):
        return None
    if not (abs(x) < 1e6 and abs(y) < 1e6):
        return None
    return [round(-y), round(x)]


class LiveView:
    """The SDK's WebSocket server on `recorder.context`, with task services on `node`."""

    def __init__(self, recorder: Any, node: Any, host: str, port: int, access: LiveAccess | None = None) -> None:
        access = access or LiveAccess()
        self._node = node
        self._recorder = recorder
        self._keys = node.keys
        self._click_channels: set[tuple[int, int]] = set()  # (client id, its channel id) on CLICK_TOPIC
        record = _model_schema(m.TaskRecord)
        task_id = _schema("qubot_fleet.TaskId", _TASK_ID_SCHEMA)
        services = [
            Service(
                "submit",
                schema=ServiceSchema("qubot_fleet.Submit", request=_submit_schema(), response=record),
                handler=guard(access, "submit", self._submit, self._note),
            ),
            Service(
                "cancel",
                schema=ServiceSchema("qubot_fleet.Cancel", request=task_id, response=record),
                handler=guard(access, "cancel", self._cancel, self._note),
            ),
            Service(
                "retry",
                schema=ServiceSchema("qubot_fleet.Retry", request=task_id, response=record),
                handler=guard(access, "retry", self._retry, self._note),
            ),
        ]
        self._recorder = recorder
        calls = services if access.calls else None  # read-only unless the operator gave a token
        self.server = start_live_server(
            recorder.context,
            f"qubot-fleet {recorder.fleet}",
            host,
            port,
            calls,
            access.server_options(),
            listener=self if access.calls else None,  # clicks are calls too
        )
        self.host = host
        self.port = self.server.port
        self._scheme = access.scheme
        self.calls = access.calls

    @property
    def url(self) -> str:
        return f"{self._scheme}://{self.host}:{self.port}"

    def _note(self, line: str, allowed: bool) -> None:
        self._recorder.note(line, m.now_ns(), warning=not allowed)

    def _call(self, key: str, raw: bytes, handler: Any, body: Any) -> bytes:
        """One service call through a mainframe handler, recorded like the query it stands for."""
        try:
            reply = encode(handler(rpc.Request(key=key, body=body, parameters={}, raw=raw)))
        except rpc.RequestError as exc:
            self._node._observe(key, raw, encode(m.ErrorReply(error=exc.error, detail=exc.detail)), False)
            raise Refused(_sentence(exc.detail if exc.detail is not None else exc.error)) from None
        self._node._observe(key, raw, reply, True)
        return reply

    def _task_id(self, payload: bytes) -> str:
        try:
            value = json.loads(payload)
        except ValueError:
            value = None
        if not isinstance(value, dict) or not isinstance(value.get("task_id"), str):
            raise Refused('the request must be {"task_id": "<id>"}.')
        return str(value["task_id"])

    def _submit(self, request: ServiceRequest) -> bytes:
        payload = with_request_id(bytes(request.payload))
        try:
            body = decode(payload, m.TaskRequest)
        except DecodeError as exc:
            raise Refused(_sentence(exc.detail)) from None
        return self._call(self._keys.mainframe_submit, payload, self._node.queries.on_submit, body)

    def _cancel(self, request: ServiceRequest) -> bytes:
        task_id = self._task_id(bytes(request.payload))
        return self._call(self._keys.mainframe_cancel(task_id), b"", self._node.queries.on_cancel, None)

    def _retry(self, request: ServiceRequest) -> bytes:
        """A new task with the old one's kind, parameters, priority and pin."""
        task_id = self._task_id(bytes(request.payload))
        old = decode(self._call(self._keys.mainframe_task(task_id), b"", self._node.queries.on_get, None), m.TaskRecord)
        again = m.TaskRequest(
            request_id=fresh_request_id(f"retry-{task_id}"),
            kind=old.kind,
            params=old.params,
            priority=old.priority,
            qubot=old.pinned,
        )
        return self._call(self._keys.mainframe_submit, encode(again), self._node.queries.on_submit, again)

    # ---- clicks in the 3-D panel (the SDK's listener; its own thread, never zenoh's) ----

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        if channel.topic == CLICK_TOPIC and len(self._click_channels) < 10_000:
            self._click_channels.add((client.id, channel.id))

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        self._click_channels.discard((client.id, client_channel_id))

    def on_message_data(self, client: Any, client_channel_id: int, payload: bytes) -> None:
        if (client.id, client_channel_id) not in self._click_channels:
            return
        cell = clicked_cell(bytes(payload))
        if cell is None:
            self._recorder.note("a click that is not a point was ignored.", m.now_ns(), warning=True, name="foxglove")
            return
        request = m.TaskRequest(request_id=fresh_request_id("click"), kind="navigate", params={"goal": cell})
        try:
            record = decode(
                self._call(self._keys.mainframe_submit, encode(request), self._node.queries.on_submit, request),
                m.TaskRecord,
            )
        except Refused as exc:
            self._recorder.note(f"navigate to {cell} refused: {exc}", m.now_ns(), warning=True, name="foxglove")
            return
        except Exception as exc:  # a click must never take the live view down
            log.exception("clicked goal %s not submitted", cell)
            self._recorder.note(f"navigate to {cell} not submitted: {exc}.", m.now_ns(), warning=True, name="foxglove")
            return
        self._recorder.note(f"navigate to {cell} submitted as task {record.task_id}.", m.now_ns(), name="foxglove")

    def close(self) -> None:
        try:
            self.server.stop()
        except Exception as exc:  # stopping twice, or at interpreter exit
            log.debug("live view stop: %s", exc)
