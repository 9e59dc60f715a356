"""What goes on which MCAP channel: topic names, schemas and channel metadata.

One place decides the layout of a recording, so the recorder that writes it and the
replay tools that read it agree. Channels are per key *family*, never per task, so a
recording of a day has as many channels as one of a minute (docs/replay.md):

* a sample on a per-qubot or per-node key (state, sensor, event, mainframe and qnet
  state): topic = the key, the message type's JSON Schema (`qubot_fleet.<Type>`);
* every TaskRecord on `qf/<fleet>/task` (the task id is in the record);
* any other sample (qcomm, qnet ops, keys outside the contract) on
  `qf/<fleet>/samples/<kind>`, as an envelope `{"key": K, "message": {...}}`;
* every query the mainframe answered or sent on `qf/<fleet>/exchange/query`, every reply
  on `qf/<fleet>/exchange/reply`: envelopes `{"key", "kind", "ok", "message"}` (the
  selector, task id and qubot id are in `key`). A query's message is kept whole only when
  it is what the channel's schema says (a request its key's model accepted, or one the
  mainframe sent); anything else a peer sent (a refused request, a body on a key that
  takes none) is kept as a `PayloadDigest` (size, SHA-256, the first characters as
  text), and so is a reply from a qubot that its key's model (or ErrorReply) does not
  accept, so no one can make a recording unreadable by what they send;
* whatever does not decode on `qf/<fleet>/undecodable`, raw: `role NUL key NUL bytes`;
* liveliness changes on `qf/<fleet>/liveliness` (`LivelinessChange`);
* drawn by Foxglove: `/foxglove/scene` (`foxglove.SceneUpdate`), `/foxglove/log`
  (`foxglove.Log`), `/fleet/tasks` (the task table).

Every channel's metadata says its `role` and, for envelope channels, `layout`; the
reader (`reader.expand`) turns an envelope back into a message on its own key, so a
player and every offline tool see one message per key as before.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

from pydantic import BaseModel

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import KIND_MODELS
from qubot_fleet.contract.keys import BadKey, fleet_key, parse_key
from qubot_fleet.contract.schemas import schema_text
from qubot_fleet.contract.wire import WIRE_MODELS

SCHEMA_PREFIX = "qubot_fleet."
JSONSCHEMA = "jsonschema"
JSON = "json"
RAW = "application/octet-stream"

SCENE_TOPIC = "/foxglove/scene"
LOG_TOPIC = "/foxglove/log"
SCENE_SCHEMA = "foxglove.SceneUpdate"
LOG_SCHEMA = "foxglove.Log"

ROLES = ("sample", "undecodable", "query", "reply", "reply_err", "liveliness", "foxglove", "unknown")

# Queries are not samples; what their request and reply carry, by key kind (contract.keys).
REQUEST_MODELS: dict[str, type[BaseModel]] = {
    "qubot_bid": m.TaskRecord,
    "qubot_bids": m.BidRequest,
    "qubot_assign": m.Assignment,
    "mainframe_submit": m.TaskRequest,
}
REPLY_MODELS: dict[str, type[BaseModel]] = {
    "qubot_bid": m.Bid,
    "qubot_bids": m.Bids,
    "qubot_assign": m.Ack,
    "mainframe_submit": m.TaskRecord,
    "mainframe_tasks": m.TaskList,
    "mainframe_task": m.TaskRecord,
    "mainframe_cancel": m.TaskRecord,
}

SENT_BY_MAINFRAME = frozenset({"qubot_bid", "qubot_bids", "qubot_assign"})  # queries it asks, never answers
DIGEST_HEAD = 512  # characters of a digested request kept as text


class PayloadDigest(BaseModel):
    """A payload recorded by its digest: what a peer sent that the schema cannot describe."""

    reason: str
    bytes: int
    sha256: str
    head: str  # the first DIGEST_HEAD characters, decoded as UTF-8 (bad bytes replaced)


def keeps_request(kind: str, ok: bool, data: bytes) -> bool:
    """Whether a query's payload is recorded as it came (else as a PayloadDigest)."""
    if not data:
        return True
    return kind in REQUEST_MODELS and (ok or kind in SENT_BY_MAINFRAME)


def keeps_reply(kind: str, ok: bool, data: bytes) -> bool:
    """Whether a reply is recorded as it came: ours always; a qubot's when it is valid."""
    if kind not in SENT_BY_MAINFRAME or not data:
        return True
    model = REPLY_MODELS[kind] if ok else m.ErrorReply
    try:
        model.model_validate_json(data)
    except ValueError:
        return False
    return True


def digest_payload(data: bytes, ok: bool, reason: str | None = None) -> bytes:
    import hashlib

    reason = reason or ("refused" if not ok else "a body this key does not take")
    head = data[: DIGEST_HEAD * 4].decode("utf-8", "replace")[:DIGEST_HEAD]
    digest = PayloadDigest(reason=reason, bytes=len(data), sha256=hashlib.sha256(data).hexdigest(), head=head)
    return digest.model_dump_json().encode()


MODELS_BY_SCHEMA: dict[str, type[BaseModel]] = {SCHEMA_PREFIX + model.__name__: model for model in WIRE_MODELS}


@dataclass(frozen=True)
class SchemaSpec:
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelSpec:
    """A channel to register: its topic, message encoding, schema (or None) and metadata."""

    topic: str
    message_encoding: str
    schema: SchemaSpec | None
    metadata: dict[str, str] = field(default_factory=dict)
    model: type[BaseModel] | None = None


@cache
def model_schema(model: type[BaseModel]) -> SchemaSpec:
    return SchemaSpec(SCHEMA_PREFIX + model.__name__, JSONSCHEMA, schema_text(model).encode())


@cache
def foxglove_schema(name: str) -> SchemaSpec:
    """The Foxglove well-known JSON Schema shipped as package data (data/schemas/)."""
    text = resources.files("qubot_fleet").joinpath(f"data/schemas/{name}.json").read_text("utf-8")
    json.loads(text)  # a broken package file fails here, loudly, not in Foxglove
    return SchemaSpec(name, JSONSCHEMA, text.encode())


def strip_parameters(key: str) -> str:
    """`qf/f/mainframe/tasks?state=queued` -> `qf/f/mainframe/tasks`: a channel per key."""
    return str(key).split("?", 1)[0]


def key_kind(key: str) -> str | None:
    try:
        return parse_key(key).kind
    except BadKey:
        return None


def sample_channel(key: str) -> ChannelSpec:
    """The channel for a decodable sample on `key`, or an `unknown` one for keys outside the contract."""
    kind = key_kind(key)
    model = KIND_MODELS.get(kind) if kind else None
    if model is None:
        return ChannelSpec(key, JSON, None, {"role": "unknown", "key": key, "kind": kind or ""})
    return ChannelSpec(key, JSON, model_schema(model), {"role": "sample", "key": key, "kind": kind or ""}, model)


def liveliness_topic(fleet: str) -> str:
    return fleet_key(fleet, "liveliness")


def liveliness_channel(fleet: str) -> ChannelSpec:
    return ChannelSpec(
        liveliness_topic(fleet),
        JSON,
        model_schema(m.LivelinessChange),
        {"role": "liveliness", "key": fleet_key(fleet, "**")},
        m.LivelinessChange,
    )


def scene_channel() -> ChannelSpec:
    return ChannelSpec(SCENE_TOPIC, JSON, foxglove_schema(SCENE_SCHEMA), {"role": "foxglove"})


def log_channel() -> ChannelSpec:
    return ChannelSpec(LOG_TOPIC, JSON, foxglove_schema(LOG_SCHEMA), {"role": "foxglove"})


# ---- families: a bounded set of channels, whatever the fleet's history ----------------

PER_KEY_KINDS = frozenset({"qubot_state", "qubot_sensor", "qubot_event", "mainframe_state", "qnet_state"})
TASKS_TOPIC = "/fleet/tasks"
ENVELOPE = "envelope"
TASK_FAMILY = "task"
RAW_FRAME = "frame"  # undecodable: role NUL key NUL payload


def _hoisted(models: tuple[type[BaseModel], ...]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Refs to each model and one `$defs` for all of them (a nested `$defs` would not resolve)."""
    defs: dict[str, Any] = {}
    refs: list[dict[str, Any]] = []
    for model in models:
        schema = json.loads(schema_text(model))
        defs.update(schema.pop("$defs", {}))
        schema.pop("$schema", None)
        schema.pop("$id", None)
        defs[model.__name__] = schema
        refs.append({"$ref": f"#/$defs/{model.__name__}"})
    return refs, defs


@cache
def envelope_schema(name: str, models: tuple[type[BaseModel], ...], exchange: bool) -> SchemaSpec:
    """An envelope's JSON Schema: the key and, inside, one of `models` (or any object)."""
    refs, defs = _hoisted(models)
    message: dict[str, Any] = {"anyOf": [*refs, {"type": "null"}]} if refs else {"type": "object"}
    props: dict[str, Any] = {"key": {"type": "string"}, "message": message}
    if exchange:
        props["kind"] = {"type": "string"}
        props["ok"] = {"type": "boolean"}
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "type": "object",
        "properties": props,
        "required": sorted(props),
        "$defs": defs,
    }
    return SchemaSpec(name, JSONSCHEMA, json.dumps(schema, sort_keys=True).encode())


def task_family(fleet: str) -> ChannelSpec:
    topic = fleet_key(fleet, "task")
    meta = {"role": "sample", "key": topic + "/<task_id>", "kind": "task", "layout": TASK_FAMILY}
    return ChannelSpec(topic, JSON, model_schema(m.TaskRecord), meta, m.TaskRecord)


def sample_family(fleet: str, kind: str | None) -> ChannelSpec:
    """Samples of a kind without a channel per key: one envelope channel per kind."""
    model = KIND_MODELS.get(kind) if kind else None
    name = kind or "other"
    models = (model,) if model is not None else ()
    schema = envelope_schema(f"{SCHEMA_PREFIX}Envelope.{name}", models, False)
    meta = {"role": "sample" if model else "unknown", "kind": name, "layout": ENVELOPE}
    return ChannelSpec(fleet_key(fleet, f"samples/{name}"), JSON, schema, meta)


def route(fleet: str, key: str) -> ChannelSpec:
    """The channel a sample on `key` goes to."""
    kind = key_kind(key)
    if kind in PER_KEY_KINDS:
        return sample_channel(key)
    if kind == "task":
        return task_family(fleet)
    return sample_family(fleet, kind)


def exchange_family(fleet: str, part: str) -> ChannelSpec:
    """`part` is query or reply (an error reply is a reply with ok false)."""
    if part == "query":
        models: tuple[type[BaseModel], ...] = tuple(dict.fromkeys([*REQUEST_MODELS.values(), PayloadDigest]))
    else:
        models = tuple(dict.fromkeys([*REPLY_MODELS.values(), m.ErrorReply, PayloadDigest]))
    schema = envelope_schema(f"{SCHEMA_PREFIX}Exchange.{part}", models, True)
    meta = {"role": part, "layout": ENVELOPE}
    return ChannelSpec(fleet_key(fleet, f"exchange/{part}"), JSON, schema, meta)


def undecodable_family(fleet: str) -> ChannelSpec:
    return ChannelSpec(fleet_key(fleet, "undecodable"), RAW, None, {"role": "undecodable", "layout": RAW_FRAME})


def tasks_table_channel() -> ChannelSpec:
    schema = {
        "title": "qubot_fleet.TaskTable",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "tasks": {"type": "array", "items": {"type": "object"}},
            "counts": {"type": "object"},
        },
    }
    spec = SchemaSpec("qubot_fleet.TaskTable", JSONSCHEMA, json.dumps(schema).encode())
    return ChannelSpec(TASKS_TOPIC, JSON, spec, {"role": "foxglove"})


def envelope(key: str, message: bytes | None) -> bytes:
    """`{"key": K, "message": M}` built from bytes: no parsing, no re-serialising."""
    return b'{"key":' + json.dumps(key).encode() + b',"message":' + (message or b"null") + b"}"


def exchange_envelope(key: str, kind: str, ok: bool, message: bytes | None) -> bytes:
    head = b'{"key":' + json.dumps(key).encode() + b',"kind":' + json.dumps(kind).encode()
    return head + (b',"ok":true' if ok else b',"ok":false') + b',"message":' + (message or b"null") + b"}"


def frame(role: str, key: str, data: bytes) -> bytes:
    return role.encode() + b"\0" + key.encode("utf-8", "replace") + b"\0" + data


def unframe(data: bytes) -> tuple[str, str, bytes]:
    parts = data.split(b"\0", 2)
    if len(parts) != 3:
        return "sample", "", data
    return parts[0].decode("utf-8", "replace"), parts[1].decode("utf-8", "replace"), parts[2]


def looks_like_object(data: bytes) -> bool:
    """The hot path's only check: a JSON object's first and last bytes (whitespace aside)."""
    stripped = data.strip()
    return stripped[:1] == b"{" and stripped[-1:] == b"}"
