"""Family channels back into one channel per key (the layout of `channels.py`).

The recorder writes many keys on one family channel (an envelope per message, task
records on one channel, undecodable payloads framed with their key); a reader that wants
the mesh's own view expands each message to the channel of its key, role and model.
"""

from __future__ import annotations

import json

from qubot_fleet.contract.codec import KIND_MODELS
from qubot_fleet.recording.channels import (
    ENVELOPE,
    RAW_FRAME,
    REPLY_MODELS,
    REQUEST_MODELS,
    SCHEMA_PREFIX,
    TASK_FAMILY,
    PayloadDigest,
    key_kind,
    unframe,
)
from qubot_fleet.recording.items import ChannelInfo, Item

DIGEST_FIELDS = set(PayloadDigest.model_fields)


class Expander:
    """Family channels back into one channel per key (the layout of channels.py)."""

    def __init__(self) -> None:
        self._infos: dict[tuple[int, str, str], ChannelInfo] = {}

    def _info(self, base: ChannelInfo, key: str, role: str, topic: str, type_name: str, encoding: str) -> ChannelInfo:
        cache_key = (base.id, topic, role)
        info = self._infos.get(cache_key)
        if info is None:
            meta = {"role": role, "key": key, "kind": key_kind(key) or "", "family": base.topic}
            schema = SCHEMA_PREFIX + type_name if type_name else ""
            info = ChannelInfo(base.id, topic, encoding, schema, "jsonschema" if schema else "", meta)
            if len(self._infos) < 100_000:
                self._infos[cache_key] = info
        return info

    def expand(self, item: Item) -> Item:
        ch = item.channel
        layout = ch.metadata.get("layout")
        if layout == RAW_FRAME:
            of, key, data = unframe(item.data)
            info = self._info(ch, key, "undecodable", f"{key}/undecodable", "", "application/octet-stream")
            info.metadata["of"] = of
            return item._replace(channel=info, data=data)
        value = item.decoded()
        if layout == TASK_FAMILY:
            task_id = value.get("task_id") if isinstance(value, dict) else None
            if not isinstance(task_id, str):
                return item
            key = f"{ch.topic}/{task_id}"
            return item._replace(channel=self._info(ch, key, "sample", key, "TaskRecord", "json"))
        if layout != ENVELOPE or not isinstance(value, dict) or not isinstance(value.get("key"), str):
            return item
        key = value["key"]
        plain = key.split("?", 1)[0]
        kind = key_kind(plain) or ""
        message = value.get("message")
        data = b"" if message is None else json.dumps(message, separators=(",", ":")).encode()
        role = ch.role
        if role in ("query", "reply"):
            if isinstance(message, dict) and set(message) == DIGEST_FIELDS:
                model = "PayloadDigest"
            elif role == "reply" and value.get("ok") is False:
                role, model = "reply_err", "ErrorReply"
            else:
                found = (REQUEST_MODELS if role == "query" else REPLY_MODELS).get(kind)
                model = found.__name__ if found else ""
            info = self._info(
                ch, plain, role, f"{plain}/{role}", model, "json" if model else "application/octet-stream"
            )
        else:
            found = KIND_MODELS.get(kind)
            role = "sample" if found else "unknown"
            info = self._info(ch, plain, role, plain, found.__name__ if found else "", "json")
        return item._replace(channel=info, data=data)
