"""A small Foxglove WebSocket client for the tests: just enough of the protocol (the SDK's
subprotocol `foxglove.sdk.v1`): channels, subscriptions, service calls, playback control."""

from __future__ import annotations

import asyncio
import json
import struct
import time
from typing import Any

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveClient:
    """Just enough of the Foxglove WebSocket protocol: channels, subscriptions, service calls."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.channels: dict[str, dict[str, Any]] = {}
        self.services: dict[str, dict[str, Any]] = {}
        self.subs: dict[int, str] = {}
        self.messages: list[tuple[str, int, bytes]] = []
        self.responses: dict[int, bytes] = {}
        self.failures: dict[int, str] = {}
        self.playback: list[tuple[int, int, float, bool, str]] = []  # status, time, speed, did_seek, id
        self.server_info: dict[str, Any] = {}
        self.token: str | None = None  # sent with every service call when set (the live view's calls)

    async def pump(self, until: Any, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            assert left > 0, f"timed out; channels {sorted(self.channels)}"
            try:
                frame = await asyncio.wait_for(self.ws.recv(), timeout=left)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    self.server_info = msg
                elif msg["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in msg["channels"]})
                elif msg["op"] == "advertiseServices":
                    self.services.update({s["name"]: s for s in msg["services"]})
                elif msg["op"] == "serviceCallFailure":
                    self.failures[msg["callId"]] = msg["message"]
            elif frame[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                self.messages.append((self.subs.get(sub, "?"), log_time, bytes(frame[13:])))
            elif frame[0] == 3:
                _service, call, n = struct.unpack_from("<III", frame, 1)
                self.responses[call] = bytes(frame[13 + n :])
            elif frame[0] == 5:
                status, now, speed, seek, n = struct.unpack_from("<BQfBI", frame, 1)
                self.playback.append((status, now, speed, bool(seek), bytes(frame[19 : 19 + n]).decode()))

    async def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sid = len(self.subs) + 1
            self.subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def call(self, service: str, request: dict[str, Any], call_id: int) -> dict[str, Any]:
        enc = b"json"
        head = struct.pack("<BIII", 2, self.services[service]["id"], call_id, len(enc))
        body = {**request, "token": self.token} if self.token is not None else request
        await self.ws.send(head + enc + json.dumps(body).encode())
        await self.pump(lambda: call_id in self.responses or call_id in self.failures, 15)
        assert call_id not in self.failures, self.failures[call_id]
        return json.loads(self.responses[call_id])

    async def control(self, play: bool, speed: float, seek_ns: int | None, request_id: str) -> None:
        """A PlaybackControlRequest (client opcode 3): play or pause, a speed, maybe a seek."""
        rid = request_id.encode()
        body = struct.pack("<BfBQI", 0 if play else 1, speed, seek_ns is not None, seek_ns or 0, len(rid))
        await self.ws.send(bytes([3]) + body + rid)
