"""Sink process: a bare zenoh subscriber (the yardstick) or the real recorder, reporting counts.

Run as `python -m qubot_fleet.bench.sink --mode bare|recorder --fleet F -e ENDPOINT
[--out FILE]`. Prints `sink ready`, then every `--every` seconds and at the end a line
`sink-report {json}` with: received (samples the zenoh callback saw on qf/F/qubot/*/state),
written (messages the Recorder has written; bare: = received), cpu (seconds so far).
SIGINT/SIGTERM ends it; the recorder then drains its queue and finishes the file.

`echo` answers queries on `qf/F/bench/echo` (a reply in the callback: the cheapest
queryable). `bare` is the cheapest useful subscriber: a callback that counts. `recorder` is exactly
what `qubot-fleet record` runs: Recorder + RecordingSubscriber on `qf/F/**`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

from qubot_fleet.contract.keys import Keys


class _Bare:
    def __init__(self, session, fleet: str) -> None:
        self.received = 0
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(Keys(fleet).everything, self._on_sample)

    def _on_sample(self, sample) -> None:
        self.received += 1  # one zenoh thread calls this; a counter is all the work

    def counts(self) -> dict[str, int]:
        return {"received": self.received, "written": self.received}

    def close(self) -> None:
        self._sub.undeclare()


class _Echo:
    """A queryable on `qf/<fleet>/bench/echo` that answers every query with its own payload
    from a worker thread (never from the zenoh callback, as mesh.rpc.QueryServer does):
    the floor of a query round trip, the dispatch yardstick."""

    def __init__(self, session, fleet: str) -> None:
        import zenoh

        self.received = 0
        self._q = session.declare_queryable(Keys(fleet).bench_echo, zenoh.handlers.FifoChannel(1024))
        self._worker = threading.Thread(target=self._serve, name="echo", daemon=True)
        self._worker.start()

    def _serve(self) -> None:
        try:
            for query in self._q:
                self.received += 1
                payload = query.payload.to_bytes() if query.payload is not None else b""
                query.reply(query.key_expr, payload)
                query.drop()  # the final answer goes now, not when the next query replaces this one
        except Exception:  # the queryable was undeclared
            return

    def counts(self) -> dict[str, int]:
        return {"received": self.received, "written": self.received}

    def close(self) -> None:
        self._q.undeclare()


class _Recorded:
    def __init__(self, session, fleet: str, out: str) -> None:
        from qubot_fleet.nodes.recorder import Recorder, RecordingSubscriber

        self.recorder = Recorder(out, fleet, {"config.source": "qubot-fleet bench"})
        self.sub = RecordingSubscriber(session, self.recorder, fleet)

    def counts(self) -> dict[str, int]:
        s = self.recorder.stats()
        return {"received": self.sub.received, "written": int(s["messages"]), "errors": int(s["errors"])}

    def close(self) -> None:
        self.sub.close()
        self.recorder.close()


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="qubot_fleet.bench.sink")
    p.add_argument("--mode", choices=("bare", "recorder", "echo"), required=True)
    p.add_argument("--fleet", required=True)
    p.add_argument("-e", "--connect", action="append", default=[])
    p.add_argument("--out", default=None)
    p.add_argument("--every", type=float, default=0.25)
    args = p.parse_args(argv)
    if args.mode == "recorder" and not args.out:
        p.error("--out is required with --mode recorder")

    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging

    init_zenoh_logging()
    stop = StopFlag()

    def report(final: bool = False) -> None:
        data = dict(sink.counts(), cpu=_cpu(), t=time.monotonic(), final=final)
        print("sink-report " + json.dumps(data), flush=True)

    with open_session(MeshOptions(mode="peer", connect=args.connect)) as session:
        sink: _Bare | _Echo | _Recorded
        if args.mode == "bare":
            sink = _Bare(session, args.fleet)
        elif args.mode == "echo":
            sink = _Echo(session, args.fleet)
        else:
            sink = _Recorded(session, args.fleet, args.out)
        print("sink ready", flush=True)
        while not stop.wait(args.every):
            report()
        sink.close()
        report(final=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
