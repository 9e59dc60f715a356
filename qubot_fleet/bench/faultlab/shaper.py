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

The model (`bench.faultlab.shaping.LinkModel`) is pure (no clock, no sockets: `now` comes in,
release times go out); the relay here (`serve`) is plain asyncio. Run as a process:
`python -m qubot_fleet.bench.faultlab.shaper --route 127.0.0.1:7501=10.20.0.1:7447 --delay-ms 20`.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from qubot_fleet.bench.faultlab.shaping import LinkModel, Shaping

QUEUE_SEGMENTS = 4096  # per direction; a full queue stops reading (back-pressure, ~6 MB)
CONNECT_TIMEOUT_S = 5.0  # a cut link never answers the SYN: give up and close the dialler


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
    parser = argparse.ArgumentParser(
        prog="python -m qubot_fleet.bench.faultlab.shaper", description=__doc__.split("\n")[0]
    )
    add = parser.add_argument
    add("--route", action="append", default=[], required=True, help="LISTEN_HOST:PORT=TARGET_HOST:PORT (repeatable)")
    add("--seed", type=int, default=0)
    Shaping.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        routes = [Route.parse(r) for r in args.route]
        shaping = Shaping.from_args(args)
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
