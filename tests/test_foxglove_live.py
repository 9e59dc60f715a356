"""The live view, as Foxglove sees it: a real WebSocket client (`websockets`, subprotocol
`foxglove.sdk.v1`, the SDK's own) against a real fleet's mainframe (router, mainframe
with --foxglove, one real qubot as its own process)."""

from __future__ import annotations

import asyncio
import json
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import small_mcap
import websockets
from conftest import Processes, free_port, start_router
from foxglove_ws import SUBPROTOCOL, FoxgloveClient
from mcap.reader import make_reader
from test_recorder_mcap import _validate_all

pytestmark = pytest.mark.slow

TOKEN = "live-view-token-" + uuid.uuid4().hex


def _scene_positions(data: bytes) -> list[tuple[float, float]]:
    update = json.loads(data)
    return [
        (e["spheres"][0]["pose"]["position"]["x"], e["spheres"][0]["pose"]["position"]["y"])
        for e in update["entities"]
        if e["id"] == "qubot/q01"
    ]


@pytest.fixture
def live_fleet(tmp_path: Path) -> Any:
    procs = Processes()
    try:
        router = start_router(procs)
        port = free_port()
        token_file = tmp_path / "foxglove.token"
        token_file.write_text(TOKEN)
        token_file.chmod(0o600)
        mainframe = procs.start(
            "mainframe",
            "--db",
            str(tmp_path / "fleet.db"),
            "--record",
            str(tmp_path / "fleet.mcap"),
            "--map",
            "rooms_with_corridor",
            "--foxglove",
            f"127.0.0.1:{port}",
            "--foxglove-token-file",
            str(token_file),
            *router.mesh_args,
            name="mainframe",
        )
        mainframe.wait_for("mainframe ready", timeout=30)
        qubot = procs.start("qubot", "--id", "q01", "--start", "0,0", "--rate", "10", *router.mesh_args, name="q01")
        qubot.wait_for("ready", timeout=30)
        yield port, mainframe, tmp_path
    finally:
        procs.close()


def test_foxglove_client_sees_channels_scenes_and_submits_a_task(live_fleet: Any) -> None:
    port, mainframe, folder = live_fleet

    async def session() -> None:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            c = FoxgloveClient(ws)
            c.token = TOKEN
            await c.pump(lambda: {"/foxglove/scene", "qf/default/qubot/q01/state"} <= set(c.channels), 20)
            await c.pump(lambda: {"submit", "cancel", "retry"} <= set(c.services), 5)
            assert c.channels["qf/default/qubot/q01/state"]["schemaName"] == "qubot_fleet.QubotState"
            await c.subscribe("/foxglove/scene", "qf/default/qubot/q01/state")
            await c.pump(lambda: any(t == "/foxglove/scene" and _scene_positions(d) for t, _, d in c.messages), 10)
            await c.pump(lambda: any(t == "qf/default/qubot/q01/state" for t, _, d in c.messages), 10)

            record = await c.call(
                "submit", {"request_id": uuid.uuid4().hex, "kind": "navigate", "params": {"goal": [0, 3]}}, 1
            )
            assert record["state"] in ("queued", "assigned") and record["task_id"]

            # a move: the first state with a new cell, then a scene drawing it within 1 s
            first = json.loads(next(d for t, _, d in c.messages if t == "qf/default/qubot/q01/state"))["cell"]

            def moved() -> tuple[int, list[int]] | None:
                for i, (t, _, d) in enumerate(c.messages):
                    if t == "qf/default/qubot/q01/state" and json.loads(d)["cell"] != first:
                        return i, json.loads(d)["cell"]
                return None

            await c.pump(lambda: moved() is not None, 20)
            at, _cell = moved()  # type: ignore[misc]  # (the scene may draw a later cell: the latest)
            moved_at = time.monotonic()
            old = (float(first[1]), -float(first[0]))

            def drawn() -> bool:
                return any(
                    t == "/foxglove/scene" and any(p != old for p in _scene_positions(d)) for t, _, d in c.messages[at:]
                )

            await c.pump(drawn, 5)
            assert time.monotonic() - moved_at < 1.0

            # the task completes (the ledger, the mainframe's own file, read-only, says so)
            await c.pump(lambda: _done(folder, record) is not None, 60)
            assert _done(folder, record) == "completed"

            # retry: a new task with the same kind and parameters; cancel it; a bad id fails in one line
            again = await c.call("retry", {"task_id": record["task_id"]}, 2)
            assert again["task_id"] != record["task_id"] and again["params"] == record["params"]
            canceled = await c.call("cancel", {"task_id": again["task_id"]}, 3)
            assert canceled["task_id"] == again["task_id"]
            await c.pump(lambda: _done(folder, again) is not None, 30)
            assert _done(folder, again) in ("canceled", "completed")  # it may have finished first
            with pytest.raises(AssertionError, match=r"not-found|no task|unknown"):
                await c.call("cancel", {"task_id": "t9999"}, 4)

    asyncio.run(session())
    # what was shown is what was recorded: the file reads back and every JSON message validates
    assert mainframe.stop() == 0
    with open(folder / "fleet.mcap", "rb") as f:
        reader = make_reader(f)
        count = reader.get_summary().statistics.message_count
        topics = {c.topic for _s, c, _m in reader.iter_messages()}
    assert {"/foxglove/scene", "/fleet/tasks", "qf/default/task", "qf/default/exchange/reply"} <= topics
    assert _validate_all(folder / "fleet.mcap") > 0
    with open(folder / "fleet.mcap", "rb") as f:
        assert count == sum(1 for _ in small_mcap.read_message(f))


def _done(folder: Path, record: dict[str, Any]) -> str | None:
    """The task's state in the ledger (the mainframe's own SQLite file, read-only)."""
    import sqlite3

    with sqlite3.connect(f"file:{folder / 'fleet.db'}?mode=ro", uri=True) as db:
        row = db.execute("SELECT state FROM tasks WHERE task_id = ?", (record["task_id"],)).fetchone()
    return row[0] if row and row[0] in ("completed", "failed", "canceled") else None
