"""The user-space link shaper: the delay it is told, a byte stream intact and in order.

Real sockets on 127.0.0.1 (free ports chosen at run time) and the shaper as its own
process (`python -m qubot_fleet.bench.faultlab.shaper`), an echo server on a thread behind it.
"""

from __future__ import annotations

import hashlib
import random
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from qubot_fleet.bench.faultlab.shaper import Route
from qubot_fleet.bench.faultlab.shaping import MSS, TCP_RTO_MIN_MS, LinkModel, Shaping
from qubot_fleet.ops.supervisor import free_port


@contextmanager
def echo_server() -> Iterator[int]:
    """A TCP echo server on a free port (one thread per connection)."""
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]

    def serve(conn: socket.socket) -> None:
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    def accept() -> None:
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            threading.Thread(target=serve, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    try:
        yield port
    finally:
        srv.close()


@contextmanager
def shaper(target: int, shaping: Shaping, seed: int = 7) -> Iterator[int]:
    """The shaper as a process relaying a free port to `target`; its port once it says ready."""
    port = free_port()
    argv = [
        sys.executable,
        "-m",
        "qubot_fleet.bench.faultlab.shaper",
        "--route",
        f"127.0.0.1:{port}=127.0.0.1:{target}",
    ]
    proc = subprocess.Popen([*argv, *shaping.args(), "--seed", str(seed)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # blocks until the shaper prints (or exits: "")
        assert first.startswith("shaper ready"), first
        yield port
    finally:
        proc.terminate()
        proc.wait(10)


def round_trips(port: int, n: int) -> list[float]:
    """Milliseconds for `n` 64-byte pings, one at a time, each echoed in full."""
    out = []
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for i in range(n):
            msg = bytes([i % 256]) * 64
            t = time.perf_counter()
            s.sendall(msg)
            got = b""
            while len(got) < len(msg):
                got += s.recv(65536)
            out.append((time.perf_counter() - t) * 1e3)
            assert got == msg
    return out


def test_model_releases_in_order_after_the_delay() -> None:
    m = LinkModel(Shaping(delay_ms=20, jitter_ms=5), seed=1)
    now, last = 0.0, float("-inf")
    for k in range(2000):
        now += 0.0005 * (k % 7)
        for release, _end in m.schedule(now, 1 + (k * 977) % 9000):
            assert release >= last  # never reordered
            assert release >= now + 0.015 - 1e-12  # at least delay - jitter
            last = release
    assert m.held == 0


def test_model_segments_cover_the_bytes() -> None:
    ends = [end for _t, end in LinkModel(Shaping(delay_ms=1)).schedule(0.0, 3 * MSS + 5)]
    assert ends == [MSS, 2 * MSS, 3 * MSS, 3 * MSS + 5]


def test_held_fraction_and_default_rto() -> None:
    s = Shaping(delay_ms=20, hold=0.01)
    assert s.rto == pytest.approx((TCP_RTO_MIN_MS + 40) / 1e3)
    m = LinkModel(s, seed=3)
    for k in range(20_000):
        m.schedule(k * 0.01, MSS)  # far apart: a hold never blocks the next segment here
    # 20,000 segments at 1%: mean 200, sd 14.1; 5 sd either side
    assert abs(m.held - 200) < 5 * 14.1, m.held


def test_bad_shaping_and_route_are_refused() -> None:
    with pytest.raises(ValueError):
        Shaping(delay_ms=-1)
    with pytest.raises(ValueError):
        Shaping(hold=1.0)
    with pytest.raises(ValueError, match="expected LISTEN_HOST:PORT"):
        Route.parse("127.0.0.1:1")
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet.bench.faultlab.shaper", "--route", "x"], capture_output=True, text=True
    )
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr


@pytest.mark.timeout(60)
def test_shaper_adds_the_delay_it_is_told() -> None:
    delay = 30.0
    with echo_server() as target:
        direct = round_trips(target, 20)
        with shaper(target, Shaping(delay_ms=delay)) as port:
            shaped = round_trips(port, 20)
    # a round trip crosses the shaper twice: 2 x delay added. Lower bound exact (a segment
    # is never released early; 1 ms for timer rounding); the median within 40 ms above
    # (the margin for a loaded 2-core machine's scheduling), the direct path subtracted.
    assert min(shaped) >= 2 * delay - 1.0, shaped
    added = statistics.median(shaped) - statistics.median(direct)
    assert 2 * delay - 1.0 <= added <= 2 * delay + 40.0, (added, shaped, direct)


@pytest.mark.timeout(60)
def test_shaper_keeps_a_byte_stream_intact_and_in_order() -> None:
    rng = random.Random(11)
    payload = rng.randbytes(1_500_000)
    shaping = Shaping(delay_ms=3, jitter_ms=3, hold=0.02, rto_ms=10)  # jitter and holds: reordering would show
    with echo_server() as target, shaper(target, shaping) as port:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
            got = bytearray()

            def receive() -> None:
                while len(got) < len(payload) and (data := s.recv(65536)):
                    got.extend(data)

            reader = threading.Thread(target=receive)
            reader.start()
            sent = 0
            while sent < len(payload):
                n = rng.randint(1, 40_000)
                s.sendall(payload[sent : sent + n])
                sent += n
            reader.join(40)
            assert not reader.is_alive(), f"{len(got)} of {len(payload)} bytes came back"
    assert len(got) == len(payload)
    assert hashlib.sha256(got).hexdigest() == hashlib.sha256(payload).hexdigest()


@pytest.mark.timeout(30)
def test_an_unreachable_target_closes_the_dialler() -> None:
    dead = free_port()  # nothing listens there
    with shaper(dead, Shaping(delay_ms=1)) as port:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.settimeout(10)
            assert s.recv(10) == b""  # closed, not hung: the dialler (a router) tries again


def test_bench_mesh_refuses_shaped_also_without_a_delay() -> None:
    argv = [sys.executable, "-m", "qubot_fleet", "bench", "mesh", "--shaped-also"]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--shaped-also needs --delay-ms" in out.stderr, out.stderr
    assert out.stderr.strip().count("\n") == 0, out.stderr
