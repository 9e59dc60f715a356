"""Payloads in and out: one UTF-8 JSON object per message, encoding `application/json`.

Decoding never raises anything but `DecodeError`, whose text says what was wrong, so a
node can log one line, count it and carry on.
"""

from __future__ import annotations

import json
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract import traffic as t

ENCODING = "application/json"
MAX_PAYLOAD = 1 << 20  # 1 MiB: larger payloads are refused before parsing

T = TypeVar("T", bound=BaseModel)

# What each kind of key (contract.keys.parse_key) carries as a sample or a query payload.
KIND_MODELS: dict[str, type[BaseModel]] = {
    "qubot_state": m.QubotState,
    "qubot_sensor": m.SensorReading,
    "qubot_event": m.TaskEvent,
    "qubot_bid": m.TaskRecord,
    "qubot_bids": m.BidRequest,
    "qubot_assign": m.Assignment,
    "qubot_traffic": t.TrafficDirective,
    "mainframe_submit": m.TaskRequest,
    "mainframe_state": m.MainframeState,
    "mainframe_traffic": t.TrafficRequest,
    "task": m.TaskRecord,
    "qcomm": m.QcommMessage,
    "qnet_state": qm.QnetState,
    "qnet_ops": qm.QnetRequest,
}


class DecodeError(ValueError):
    """A payload that is not a valid message; `reason` is a short machine-readable tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def to_bytes(payload: Any) -> bytes:
    """Accept zenoh ZBytes, bytes, bytearray, memoryview or str."""
    if payload is None:
        return b""
    if isinstance(payload, (bytes, bytearray, memoryview)):
        return bytes(payload)
    if isinstance(payload, str):
        return payload.encode()
    to_b = getattr(payload, "to_bytes", None)
    if to_b is not None:
        return bytes(to_b())
    raise DecodeError("bad-payload", f"cannot read a payload of type {type(payload).__name__}")


def encode(message: BaseModel) -> bytes:
    return message.model_dump_json().encode()


def decode_object(payload: Any, max_size: int = MAX_PAYLOAD) -> dict[str, Any]:
    """Bytes to a JSON object, with the size limit applied first."""
    data = to_bytes(payload)
    if len(data) > max_size:
        raise DecodeError("too-large", f"payload of {len(data)} bytes exceeds the {max_size}-byte limit")
    if not data:
        raise DecodeError("empty", "empty payload, expected a JSON object")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DecodeError("not-utf8", f"payload is not UTF-8 (byte {exc.start})") from None
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise DecodeError("not-json", f"invalid JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise DecodeError("not-object", f"expected a JSON object, got {type(obj).__name__}")
    return obj


def decode(payload: Any, model: type[T], max_size: int = MAX_PAYLOAD) -> T:
    """Bytes to a validated message of type `model`.

    A well-formed payload is parsed and validated in one pass by pydantic-core (half the
    time of `json.loads` plus validation: a mainframe decodes every qubot's 10 states a
    second). Anything that pass refuses takes the careful path, which accepts exactly what
    it always accepted and says in its own words what is wrong."""
    data = to_bytes(payload)
    if 0 < len(data) <= max_size:
        try:
            return model.model_validate_json(data)
        except (ValidationError, ValueError, TypeError, RecursionError):
            pass
    obj = decode_object(data, max_size)
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        raise DecodeError("schema", f"not a valid {model.__name__}: {m.describe_validation_error(exc)}") from None
    except (ValueError, TypeError, RecursionError) as exc:
        raise DecodeError("schema", f"not a valid {model.__name__}: {exc}") from None
