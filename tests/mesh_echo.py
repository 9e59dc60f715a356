"""A separate process for the mesh tests: echoes every message type back, validated.

Queries on `qf/<fleet>/echo/<Type>` are decoded as <Type> and answered with the message
re-encoded; samples on `qf/<fleet>/in/<Type>` are decoded and put again on
`qf/<fleet>/out/<Type>`. Anything invalid gets the contract's error reply.
"""

from __future__ import annotations

import queue
import sys

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.contract.wire import WIRE_MODELS
from qubot_fleet.mesh.rpc import QueryServer, Rejections, Request, RequestError, publish
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.lifecycle import StopFlag

MODELS = {model.__name__: model for model in WIRE_MODELS}


def main() -> int:
    fleet, endpoint = sys.argv[1], sys.argv[2]
    stop = StopFlag()
    rejections = Rejections()

    def echo(req: Request) -> m.Message:
        name = req.key.rsplit("/", 1)[-1]
        model = MODELS.get(name)
        if model is None:
            raise RequestError("unknown-type", f"no message type {name!r}")
        try:
            return decode(req.raw, model)
        except DecodeError as exc:
            raise RequestError(exc.reason, exc.detail) from None

    samples: queue.Queue = queue.Queue()
    with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
        server = QueryServer(session, f"qf/{fleet}/echo/*", echo, None, rejections)
        sub = session.declare_subscriber(
            f"qf/{fleet}/in/*", lambda s: samples.put((str(s.key_expr), s.payload.to_bytes()))
        )
        print("echo ready", flush=True)
        while not stop.is_set():
            try:
                key, raw = samples.get(timeout=0.2)
            except queue.Empty:
                continue
            name = key.rsplit("/", 1)[-1]
            try:
                publish(session, f"qf/{fleet}/out/{name}", decode(raw, MODELS[name]))
            except (DecodeError, KeyError) as exc:
                rejections.add("sample", key, str(exc))
        sub.undeclare()
        server.close()
    print(f"echo stopped rejected={rejections.total}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
