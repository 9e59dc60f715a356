"""A user-space link shaper: a TCP relay that delays each direction of a byte stream.

Why: the multi-host bench wants its router-to-router links slowed the way `tc netem
delay` would, and this kernel has no `sch_netem` (nor classifiers, actions, iptables or
modules to load). So a router dials a relay on its own loopback instead of the other
host's router; the relay dials that router across the link and passes the bytes both
ways, each segment (`MSS` bytes) released `delay` (+- uniform `jitter`) after it was
read. Order is kept: a segment is never released before the one ahead of it, so
jitter stretches delays but never reorders (netem reorders; a TCP stream cannot).

Loss is not emulated, and cannot be from here: the relay sits on two TCP connections,
and the kernel retransmits whatever the wire drops, so the stream a zenoh router reads
never has a hole. What packet loss does to a TCP stream is hold back the lost segment
(and, in order, everything behind it) until its retransmission; `LinkModel`'s `hold`
models exactly that and is named as such: that fraction of segments is held one RTO
(default the Linux minimum, 200 ms, plus the round trip the delay makes), with
head-of-line blocking for what follows. It is a model of TCP's response, not loss.

The model (`LinkModel`) is pure (no clock, no sockets: `now` comes in, release times
go out); the relay (`serve`) is plain asyncio. Run as a process:
`python -m qubot_fleet.ops.shaper --route 127.0.0.1:7501=10.20.0.1:7447 --delay-ms 20`.
"""

from __future__ import annotations

import argparse
import asyncio
import random
import signal
import sys
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field

MSS = 1448  # bytes per segment: a 1500-byte MTU less IP and TCP headers with timestamps
TCP_RTO_MIN_MS = 200.0  # Linux's minimum retransmission timeout
QUEUE_SEGMENTS = 4096  # per direction; a full queue stops reading (back-pressure, ~6 MB)
CONNECT_TIMEOUT_S = 5.0  # a cut link never answers the SYN: give up and close the dialler


@dataclass(frozen=True)
class Shaping:
    """What a shaped link adds, per direction (one owner of these figures and their flags)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    hold: float = 0.0  # fraction of segments held one RTO (the model of TCP loss); 0 = none
    rto_ms: float | None = None  # None: TCP_RTO_MIN_MS + the round trip (2 x delay)

    def __post_init__(self) -> None:
        if self.delay_ms < 0 or self.jitter_ms < 0 or not 0 <= self.hold < 1 or (self.rto_ms or 0) < 0:
            raise ValueError("delay, jitter and RTO must be >= 0 and the held fraction in [0, 1)")

    @property
    def rto(self) -> float:
        """Seconds a held segment waits on top of its delay."""
        return (self.rto_ms if self.rto_ms is not None else TCP_RTO_MIN_MS + 2 * self.delay_ms) / 1e3

    def label(self) -> str:
        out = f"shaped {self.delay_ms:g} ms" + (f" +- {self.jitter_ms:g}" if self.jitter_ms else "")
        if self.hold:
            out += f", {100 * self.hold:g}% held {1e3 * self.rto:.0f} ms (TCP-loss model)"
        return out + " each way"

    def args(self) -> list[str]:
        """The flags that give this shaping to `python -m qubot_fleet.ops.shaper`."""
        out = ["--delay-ms", f"{self.delay_ms:g}", "--jitter-ms", f"{self.jitter_ms:g}", "--hold", f"{self.hold:g}"]
        return out + (["--rto-ms", f"{self.rto_ms:g}"] if self.rto_ms is not None else [])


@dataclass
class LinkModel:
    """One direction of a link: when each segment of what was read at `now` may leave."""

    shaping: Shaping
    seed: int = 0
    held: int = 0
    segments: int = 0
    _last: float = float("-inf")
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def schedule(self, now: float, nbytes: int) -> list[tuple[float, int]]:
        """(release time, end offset) per segment of `nbytes` read at `now`; times never decrease."""
        s, out = self.shaping, []
        for end in range(MSS, nbytes + MSS, MSS):
            t = now + max(0.0, s.delay_ms / 1e3 + self._rng.uniform(-s.jitter_ms, s.jitter_ms) / 1e3)
            if s.hold and self._rng.random() < s.hold:
                t += s.rto
                self.held += 1
            self._last = max(self._last, t)
            self.segments += 1
            out.append((self._last, min(end, nbytes)))
        return out


@dataclass(frozen=True)
class Route:
    """Listen here, relay to there (`host:port=host:port`)."""

    listen: tuple[str, int]
    target: tuple[str, int]

    @classmethod
    def parse(cls, text: str) -> Route:
        try:
            a, b = text.split("=")
            (lh, lp), (th, tp) = a.rsplit(":", 1), b.rsplit(":", 1)
            return cls((lh, int(lp)), (th, int(tp)))
        except ValueError:
            raise ValueError(f"route {text!r}: expected LISTEN_HOST:PORT=TARGET_HOST:PORT") from None


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, model: LinkModel) -> None:
    """Copy reader to writer, each segment released at its scheduled time, in order."""
    loop = asyncio.get_running_loop()
    q: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue(maxsize=QUEUE_SEGMENTS)

    async def feed() -> None:
        try:
            while data := await reader.read(65536):
                start = 0
                for release, end in model.schedule(loop.time(), len(data)):
                    await q.put((release, data[start:end]))
                    start = end
        except OSError:
            pass  # a reset reads as the end of the stream
        await q.put(None)

    async def drain() -> None:
        while (item := await q.get()) is not None:
            release, chunk = item
            if (wait := release - loop.time()) > 0:
                await asyncio.sleep(wait)
            writer.write(chunk)
            await writer.drain()

    feeder = asyncio.create_task(feed())
    try:
        await drain()
    except OSError:
        pass  # the far end went away: the relay closes both
    finally:
        feeder.cancel()


async def _relay(
    down_r: asyncio.StreamReader, down_w: asyncio.StreamWriter, route: Route, shaping: Shaping, seed: int
) -> None:
    """One connection: dial the target, pump both ways; either end closing closes both."""
    try:
        up_r, up_w = await asyncio.wait_for(asyncio.open_connection(*route.target), CONNECT_TIMEOUT_S)
    except OSError as exc:  # TimeoutError included
        print(f"shaper: {route.target[0]}:{route.target[1]} unreachable ({str(exc) or 'no answer'})", flush=True)
        down_w.close()
        return
    pumps = [
        asyncio.create_task(_pump(down_r, up_w, LinkModel(shaping, seed))),
        asyncio.create_task(_pump(up_r, down_w, LinkModel(shaping, seed + 1))),
    ]
    try:
        await asyncio.wait(pumps, return_when=asyncio.FIRST_COMPLETED)
    except asyncio.CancelledError:
        pass
    finally:
        for p in pumps:
            p.cancel()
        for w in (up_w, down_w):
            w.close()


async def serve(routes: Sequence[Route], shaping: Shaping, stop: asyncio.Event, seed: int = 0) -> None:
    """Relay every route until `stop` is set; prints `shaper ready` once all are listening."""
    count = 0
    tasks: set[asyncio.Task[None]] = set()

    def handler(route: Route) -> Callable[[asyncio.StreamReader, asyncio.StreamWriter], Awaitable[None]]:
        async def on_connect(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
            nonlocal count
            count += 1
            task = asyncio.current_task()
            if task is not None:
                tasks.add(task)
                task.add_done_callback(tasks.discard)
            await _relay(r, w, route, shaping, seed + 2 * count)

        return on_connect

    servers = [await asyncio.start_server(handler(r), *r.listen) for r in routes]
    where = ", ".join(f"{r.listen[0]}:{r.listen[1]} -> {r.target[0]}:{r.target[1]}" for r in routes)
    print(f"shaper ready: {shaping.label()}; {where}", flush=True)
    await stop.wait()
    for s in servers:
        s.close()
    for t in list(tasks):
        t.cancel()
    print(f"shaper stopping after {count} connections", flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m qubot_fleet.ops.shaper", description=__doc__.split("\n")[0])
    add = parser.add_argument
    add("--route", action="append", default=[], required=True, help="LISTEN_HOST:PORT=TARGET_HOST:PORT (repeatable)")
    add("--delay-ms", type=float, default=0.0, help="one-way delay added to each direction")
    add("--jitter-ms", type=float, default=0.0, help="uniform +- jitter on each segment's delay (never reorders)")
    add("--hold", type=float, default=0.0, help="fraction of segments held one RTO: a model of TCP loss, not loss")
    add("--rto-ms", type=float, default=None, help="the hold (default: 200 ms + 2 x delay)")
    add("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        routes = [Route.parse(r) for r in args.route]
        shaping = Shaping(args.delay_ms, args.jitter_ms, args.hold, args.rto_ms)
    except ValueError as exc:
        print(f"shaper: {exc}", file=sys.stderr)
        return 2

    async def run() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await serve(routes, shaping, stop, args.seed)

    try:
        asyncio.run(run())
    except OSError as exc:
        print(f"shaper: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
