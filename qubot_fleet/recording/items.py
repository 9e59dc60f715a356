"""What a reader hands out: a channel with its role in our layout, and one message.

Why apart from the reader (`reader.py`): the family expansion (`expand.py`) and every
offline tool build and read these values without needing the file reader itself.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from mcap.records import Channel, Schema

from qubot_fleet.recording import bounds
from qubot_fleet.recording.channels import MODELS_BY_SCHEMA

_loads: Callable[[bytes | str], Any]
try:  # optional accelerator: several times faster JSON parsing when installed
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - depends on the environment
    _loads = json.loads


@dataclass(frozen=True)
class ChannelInfo:
    """A channel with what we know about it: its role in our layout (or `foreign`)."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]

    @property
    def role(self) -> str:
        return self.metadata.get("role", "foreign")

    @property
    def key(self) -> str:
        return self.metadata.get("key", self.topic)

    @property
    def type_name(self) -> str:
        """Our message type (`QubotState`), or the foreign schema's name, or `raw`."""
        if self.schema_name.startswith("qubot_fleet."):
            return self.schema_name.split(".", 1)[1]
        return self.schema_name or "raw"

    @property
    def json(self) -> bool:
        return self.message_encoding == "json"

    @property
    def known(self) -> bool:
        return self.schema_name in MODELS_BY_SCHEMA


def channel_info(channel: Channel, schema: Schema | None) -> ChannelInfo:
    return ChannelInfo(
        channel.id,
        channel.topic,
        channel.message_encoding,
        schema.name if schema else "",
        schema.encoding if schema else "",
        dict(channel.metadata),
    )


class Item(NamedTuple):
    """One message: its channel, times, sequence and bytes; `decoded()` parses JSON on demand.
    (A tuple, not a dataclass: a file is millions of these, and a tuple is built fastest.)"""

    channel: ChannelInfo
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    def decoded(self) -> Any:
        """The JSON value for JSON channels; None when the bytes are not JSON (shown raw)."""
        if not self.channel.json or bounds.unreadable(self.data, True):
            return None
        try:
            return _loads(self.data)
        except (ValueError, UnicodeDecodeError):  # orjson's error is a ValueError too
            pass
        try:  # what orjson refuses and the stdlib reads: NaN, huge integers
            return json.loads(self.data)
        except (ValueError, UnicodeDecodeError, RecursionError):
            return None
