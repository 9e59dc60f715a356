"""The traffic layer of the scene: grants and wait arrows, as the live view serves them
(a real WebSocket client on the recorder's live server) and as drawn for each case."""

from __future__ import annotations

import asyncio
import json
import math
import time

import websockets
from foxglove_ws import SUBPROTOCOL, FoxgloveClient

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.recording.live import start_live_server
from qubot_fleet.recording.traffic_scene import TrafficLayer

S = 1_000_000_000


def _state(qubot: str, seq: int, cell: tuple[int, int], **traffic: object) -> m.QubotState:
    view = m.TrafficView(report=seq, **traffic) if traffic else None  # type: ignore[arg-type]
    return m.QubotState(id=qubot, seq=seq, stamp_ns=time.time_ns(), cell=list(cell), status="busy", traffic=view)


def test_the_live_view_serves_grants_and_wait_arrows() -> None:
    rec = Recorder(None, "default", {})
    server = start_live_server(rec.context, "test traffic scene", "127.0.0.1", 0)
    try:
        # The scene channel exists before the client connects: a channel the SDK (0.30)
        # advertises while a client is still joining may refuse that client's subscription.
        rec.record_sample("qf/default/qubot/q01/state", encode(_state("q01", 0, (3, 4))), time.time_ns())
        rec._tick()

        async def session() -> list[dict]:
            async with websockets.connect(f"ws://127.0.0.1:{server.port}", subprotocols=[SUBPROTOCOL]) as ws:
                c = FoxgloveClient(ws)
                await c.pump(lambda: "/foxglove/scene" in c.channels, 10)
                await c.subscribe("/foxglove/scene")
                waiter = _state("q02", 0, (3, 2), granted=[[3, 3]], waiting_for="q01", wait_cell=[3, 3], waited_ms=800)
                rec.record_sample("qf/default/qubot/q02/state", encode(waiter), time.time_ns())

                def seen() -> bool:
                    ids = {e["id"] for _t, _n, d in c.messages for e in json.loads(d)["entities"]}
                    return {"granted/q02", "wait/q02"} <= ids

                await c.pump(seen, 10)
                return [json.loads(d) for _t, _n, d in c.messages]

        updates = asyncio.run(session())
    finally:
        server.stop()
        rec.close()
    entities = {e["id"]: e for u in updates for e in u["entities"]}
    cube = entities["granted/q02"]["cubes"][0]
    assert (cube["pose"]["position"]["x"], cube["pose"]["position"]["y"]) == (3.0, -3.0)
    arrow = entities["wait/q02"]["arrows"][0]
    assert (arrow["pose"]["position"]["x"], arrow["pose"]["position"]["y"]) == (2.0, -3.0)
    assert math.isclose(arrow["shaft_length"] + 0.55, 2.0)  # two cells to the holder, short of its sphere


def _yaw(orientation: dict[str, float]) -> float:
    x, y, z, w = (orientation[k] for k in "xyzw")
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_arrows_point_at_the_holder_wherever_it_is_and_go_when_the_wait_ends() -> None:
    layer = TrafficLayer()
    for holder, yaw in [((1, 5), 0.0), ((5, 3), -math.pi / 2), ((1, 1), math.pi)]:  # east, south (row+1), west
        layer.see(_state("q01", 0, holder))
        entities, _ = layer.draw(_state("q02", 1, (1, 3), waiting_for="q01", wait_cell=[1, 4]), S)
        arrow = next(e for e in entities if e["id"] == "wait/q02")["arrows"][0]
        got = _yaw(arrow["pose"]["orientation"])
        assert math.isclose(math.cos(got), math.cos(yaw), abs_tol=1e-9), holder
        assert math.isclose(math.sin(got), math.sin(yaw), abs_tol=1e-9), holder
    unknown, _ = TrafficLayer().draw(_state("q02", 1, (1, 3), waiting_for="q09", wait_cell=[1, 4]), S)
    arrow = unknown[0]["arrows"][0]  # the holder never seen: towards the awaited cell
    assert math.isclose(_yaw(arrow["pose"]["orientation"]), 0.0, abs_tol=1e-9)
    entities, deletions = layer.draw(_state("q02", 2, (1, 3)), 2 * S)
    assert entities == [] and [d["id"] for d in deletions] == ["wait/q02"]
    assert layer.draw(_state("q02", 3, (1, 3)), 3 * S) == ([], [])  # deleted once, not on every state
