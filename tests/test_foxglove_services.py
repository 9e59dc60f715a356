"""The live view's services and clicks, as the shipped layout uses them: a Service Call
panel's payload has no request_id (each call is a new task), a refusal is one plain
sentence, and a point clicked in the 3-D panel (a client publish on /clicked_point)
becomes a navigate task through the submit path, or a logged refusal."""

from __future__ import annotations

import asyncio
import json
import struct
from typing import Any

import pytest
import websockets
from foxglove_ws import SUBPROTOCOL, FoxgloveClient
from test_foxglove_live import TOKEN, live_fleet  # noqa: F401  (the fixture: router, mainframe --foxglove, q01)

from qubot_fleet.recording.layout import CLICK_TOPIC

pytestmark = pytest.mark.slow
CAPABILITY_CLIENT_PUBLISH = "clientPublish"


async def failure(c: FoxgloveClient, service: str, request: dict[str, Any], call_id: int) -> str:
    with pytest.raises(AssertionError) as info:
        await c.call(service, request, call_id)
    return str(info.value).splitlines()[0]


def test_fresh_request_ids_plain_refusals_and_clicked_goals(live_fleet: Any) -> None:  # noqa: F811
    port, _mainframe, _folder = live_fleet

    async def session() -> None:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
            c = FoxgloveClient(ws)
            c.token = TOKEN  # calls are enabled for the fixture's token only
            await c.pump(lambda: {"submit", "cancel", "retry"} <= set(c.services) and "/foxglove/log" in c.channels, 20)
            assert CAPABILITY_CLIENT_PUBLISH in c.server_info["capabilities"]

            payload = {"kind": "navigate", "params": {"goal": [0, 3]}}  # what the layout's panel sends
            first = await c.call("submit", payload, 1)
            second = await c.call("submit", payload, 2)
            assert first["task_id"] != second["task_id"], "the same click twice is two tasks"
            assert first["request_id"].startswith("foxglove-") and first["request_id"] != second["request_id"]
            given = await c.call("submit", {**payload, "request_id": "mine-1"}, 3)
            again = await c.call("submit", {**payload, "request_id": "mine-1"}, 4)
            assert given["task_id"] == again["task_id"], "a request_id given by the caller still de-duplicates"

            for call_id, (service, request) in enumerate(
                [
                    ("submit", {"kind": "navigate", "params": {"goal": [99, 99]}}),
                    ("submit", {"kind": "fly", "params": {}}),
                    ("cancel", {"task_id": "t99999"}),
                    ("cancel", {"nothing": 1}),
                ],
                start=10,
            ):
                text = await failure(c, service, request, call_id)
                assert text.startswith("The mainframe refused the request: "), text
                assert "Error" not in text and text.endswith(".") and "\n" not in text, text

            await c.subscribe("/foxglove/log")
            await ws.send(json.dumps({"op": "advertise", "channels": [
                {"id": 7, "topic": CLICK_TOPIC, "encoding": "json", "schemaName": "geometry_msgs/msg/PointStamped"}
            ]}))  # fmt: skip

            async def click(x: float, y: float) -> None:
                point = {
                    "header": {"stamp": {"sec": 0, "nsec": 0}, "frame_id": "map"},
                    "point": {"x": x, "y": y, "z": 0},
                }
                await ws.send(struct.pack("<BI", 1, 7) + json.dumps(point).encode())

            def logged(text: str) -> list[str]:
                lines = [json.loads(d)["message"] for t, _n, d in c.messages if t == "/foxglove/log"]
                return [line for line in lines if text in line]

            await click(3.1, -0.2)  # x = col 3, y = -row 0: the cell [0, 3]
            await c.pump(lambda: logged("navigate to [0, 3] submitted as task"), 15)
            await click(50.0, -50.0)  # far off the 13 x 13 map
            await c.pump(lambda: logged("navigate to [50, 50] refused"), 15)
            assert "outside" in logged("navigate to [50, 50] refused")[0] or "map" in logged("[50, 50]")[0]

    asyncio.run(session())
