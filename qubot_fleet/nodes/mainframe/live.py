"""The live view: the recorder's channels served over the Foxglove WebSocket protocol.

Why on the recorder's context: the SDK's server is one more sink of the channels the
MCAP file is written from, so Foxglove shows live exactly what the file will hold
(scene, task table, log, every qubot's state and sensors). The services submit, cancel
and retry tasks through the mainframe's own query handlers (`Mainframe._on_submit`,
`_on_get`, `_on_cancel`, the functions the zenoh queryables call), so a task from
Foxglove takes the dispatcher path a task from the CLI takes, and is recorded as an
exchange the same way. The services exist only when the operator enabled calls with a
token, and every call passes `live_access.guard` first (nodes/live_access.py says what
the view exposes and why).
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


def _schema(name: str, data: bytes) -> MessageSchema:
    return MessageSchema(encoding="json", schema=Schema(name=name, encoding="jsonschema", data=data))


def _model_schema(model: type[BaseModel]) -> MessageSchema:
    return _schema(f"qubot_fleet.{model.__name__}", schema_text(model).encode())


class LiveView:
    """The SDK's WebSocket server on `recorder.context`, with task services on `node`."""

    def __init__(self, recorder: Any, node: Any, host: str, port: int, access: LiveAccess | None = None) -> None:
        access = access or LiveAccess()
        self._node = node
        self._keys = node.keys
        record = _model_schema(m.TaskRecord)
        task_id = _schema("qubot_fleet.TaskId", _TASK_ID_SCHEMA)
        services = [
            Service(
                "submit",
                schema=ServiceSchema("qubot_fleet.Submit", request=_model_schema(m.TaskRequest), response=record),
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
            recorder.context, f"qubot-fleet {recorder.fleet}", host, port, calls, access.server_options()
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
            raise RuntimeError(str(exc)) from None
        self._node._observe(key, raw, reply, True)
        return reply

    def _task_id(self, payload: bytes) -> str:
        try:
            value = json.loads(payload)
        except ValueError:
            value = None
        if not isinstance(value, dict) or not isinstance(value.get("task_id"), str):
            raise RuntimeError('the request must be {"task_id": "<id>"}')
        return str(value["task_id"])

    def _submit(self, request: ServiceRequest) -> bytes:
        payload = bytes(request.payload)
        try:
            body = decode(payload, m.TaskRequest)
        except DecodeError as exc:
            raise RuntimeError(str(exc)) from None
        return self._call(self._keys.mainframe_submit, payload, self._node._on_submit, body)

    def _cancel(self, request: ServiceRequest) -> bytes:
        task_id = self._task_id(bytes(request.payload))
        return self._call(self._keys.mainframe_cancel(task_id), b"", self._node._on_cancel, None)

    def _retry(self, request: ServiceRequest) -> bytes:
        """A new task with the old one's kind, parameters, priority and pin."""
        task_id = self._task_id(bytes(request.payload))
        old = decode(self._call(self._keys.mainframe_task(task_id), b"", self._node._on_get, None), m.TaskRecord)
        again = m.TaskRequest(
            request_id=f"retry-{task_id}-{uuid.uuid4().hex[:8]}",
            kind=old.kind,
            params=old.params,
            priority=old.priority,
            qubot=old.pinned,
        )
        return self._call(self._keys.mainframe_submit, encode(again), self._node._on_submit, again)

    def close(self) -> None:
        try:
            self.server.stop()
        except Exception as exc:  # stopping twice, or at interpreter exit
            log.debug("live view stop: %s", exc)
