"""`replay serve`: a recording served over the Foxglove WebSocket protocol answers play,
pause and seek (a real client, in this process; the server is the SDK's)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
import websockets
from conftest import free_port
from foxglove_ws import SUBPROTOCOL, FoxgloveClient

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.recording.reader import ReplayError
from qubot_fleet.recording.serve import ReplayServer

T = 1_700_000_000_000_000_000
STEP = 100_000_000  # 100 ms of log time between states
KEY = "qf/default/qubot/q01/state"
PLAYING, PAUSED = 0, 1


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    path = tmp_path / "r.mcap"
    rec = Recorder(str(path), "default", {})
    for i in range(100):  # 10 s of log time
        s = m.QubotState(id="q01", seq=i, stamp_ns=T + i * STEP, cell=(1, i % 10), status="idle")
        rec.record_sample(KEY, encode(s), T + i * STEP)
    rec.close()
    return path


def test_serve_answers_play_pause_and_seek(recording: Path) -> None:
    server = ReplayServer(str(recording), "127.0.0.1", free_port())
    try:

        async def session() -> None:
            async with websockets.connect(server.url, subprotocols=[SUBPROTOCOL]) as ws:
                c = FoxgloveClient(ws)
                await c.pump(lambda: KEY in c.channels, 10)
                assert "playbackControl" in c.server_info["capabilities"]
                await c.subscribe(KEY)
                # seek to the middle and play at 10x: every message from there on, none before
                middle = T + 50 * STEP
                await c.control(True, 10.0, middle, "seek-1")
                await c.pump(lambda: any(p[4] == "seek-1" for p in c.playback), 5)
                state = next(p for p in c.playback if p[4] == "seek-1")
                assert state[0] == PLAYING and state[1] == middle and state[3] is True
                await c.pump(lambda: len(c.messages) >= 10, 10)
                seqs = [json.loads(d)["seq"] for _t, _ns, d in c.messages]
                assert seqs[0] == 50 and seqs == list(range(50, 50 + len(seqs)))
                # pause: it says so, and sends no more once paused
                await c.control(False, 10.0, None, "pause-1")
                await c.pump(lambda: any(p[4] == "pause-1" for p in c.playback), 5)
                assert next(p for p in c.playback if p[4] == "pause-1")[0] == PAUSED
                # seek back to the start: the first message again
                c.messages.clear()
                await c.control(True, 10.0, T, "seek-2")
                await c.pump(lambda: any(json.loads(d)["seq"] == 0 for _t, _ns, d in c.messages), 10)
                await c.pump(lambda: len(c.messages) >= 5, 10)
                after = [json.loads(d)["seq"] for _t, _ns, d in c.messages]
                start = after.index(0)  # (a message sent before the pause may still have been on its way)
                assert after[start:] == list(range(len(after) - start))

        asyncio.run(session())
    finally:
        server.close()


def test_serve_refuses_a_file_that_is_not_a_recording(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not mcap")
    with pytest.raises(ReplayError, match="not an MCAP file"):
        ReplayServer(str(bad), "127.0.0.1", free_port())


def test_a_damaged_chunk_costs_its_messages_and_the_server_plays_on(procs, tmp_path: Path) -> None:
    """`replay serve` as a process, on a file with one chunk's bytes damaged: the player
    skips that chunk and serves the rest to the end; nothing dies behind a live server."""
    import signal

    from mcap.reader import make_reader

    path = tmp_path / "damaged.mcap"
    rec = Recorder(str(path), "default", {}, chunk_size=2048)
    for i in range(100):
        s = m.QubotState(id="q01", seq=i, stamp_ns=T + i * STEP, cell=(1, i % 10), status="idle")
        rec.record_sample(KEY, encode(s), T + i * STEP)
    rec.close()
    with open(path, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 4
    bad = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    for at in range(bad.chunk_start_offset + bad.chunk_length - 40, bad.chunk_start_offset + bad.chunk_length - 8):
        data[at] ^= 0x5A  # the end of its compressed records: a zstd error or a CRC mismatch
    path.write_bytes(bytes(data))

    port = free_port()
    server = procs.start("replay", "serve", str(path), "--foxglove", f"127.0.0.1:{port}", name="serve")
    server.wait_for("serving", timeout=60)

    async def session() -> list[int]:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
            c = FoxgloveClient(ws)
            await c.pump(lambda: KEY in c.channels, 10)
            await c.subscribe(KEY)
            await c.control(True, 100.0, T, "play")
            await c.pump(lambda: any(json.loads(d)["seq"] == 99 for _t, _ns, d in c.messages), 30)
            return [json.loads(d)["seq"] for _t, _ns, d in c.messages]

    seqs = asyncio.run(session())
    assert seqs[0] == 0 and seqs[-1] == 99 and 50 < len(seqs) < 100, seqs  # one chunk's messages missing
    assert server.proc.poll() is None, server.output()
    assert "Traceback" not in server.output(), server.output()
    server.signal(signal.SIGINT)
    assert server.wait_exit(20) == 0
