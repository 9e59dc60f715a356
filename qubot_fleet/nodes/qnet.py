"""The qnet process: the zenoh shell around `quantum.network.QuantumNetwork`.

`python -m qubot_fleet.nodes.qnet` (or `qubot-fleet qnet`); its flags are at the bottom.

Why a shell this thin: all the physics is in the pure core; here are only the wires.
- Quantum channel: subscribes `qcomm/*/*/qtx`, carries each message's qubits through the
  core (loss, depolarizing noise, the eavesdropper) and puts the result on
  `qcomm/<from>/<to>/qrx` for the receiver.
- Entanglement source: a queryable on `qnet/ops/<holder>` runs a holder's batch of ops
  (pair, prepare, gate, measure, send, fidelity, release). The key names the holder, so
  the router's access control can bind a holder id to a certificate.
- The same ops as a QcommMessage on `qcomm/<holder>/qnet/<channel>` (what a robot
  executor can send through its outbox), answered on `qcomm/qnet/<holder>/<reply>`.
- Heartbeat `qnet/state` at 1 Hz and a liveliness token `qnet`.
One lock serialises the two worker threads' use of the core.
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract.codec import ENCODING, DecodeError, decode, encode
from qubot_fleet.contract.keys import QUANTUM_RX, BadKey, Keys, check_id, check_link, parse_key
from qubot_fleet.mesh.rpc import QueryServer, Rejections, Request, RequestError, publish
from qubot_fleet.mesh.session import MeshOptions, add_mesh_arguments, describe, open_when_reachable, options_from_args
from qubot_fleet.nodes.entry import run_main, usage_error
from qubot_fleet.nodes.flags import probability
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.quantum.network import QnetError, QuantumNetwork

log = logging.getLogger("qubot_fleet.qnet")


class QnetConfig(BaseModel):
    """qnet's options; each checks its own range, whoever starts qnet."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    fleet: str = "default"
    loss: float = Field(0.0, ge=0.0, le=1.0)  # probability that a channel qubit is lost
    depolarize: float = Field(0.0, ge=0.0, le=1.0)  # per channel qubit and per Bell pair
    eavesdrop: tuple[str, str] | None = None  # the link an intercept-resend eavesdropper sits on
    seed: int | None = Field(None, ge=0)

    @field_validator("fleet")
    @classmethod
    def _fleet(cls, value: str) -> str:
        return check_id(value, "fleet")

    @field_validator("eavesdrop", mode="before")
    @classmethod
    def _link(cls, value: object) -> object:
        """`FROM,TO` as the flag gives it, or a pair: two different qubot ids."""
        if isinstance(value, str):
            return check_link(value)
        if isinstance(value, (tuple, list)):
            return check_link(",".join(map(str, value)))
        return value


class QnetService:
    """The core plus the handlers the zenoh callbacks feed; usable without a session."""

    def __init__(self, config: QnetConfig) -> None:
        self.config = config
        self.keys = Keys(config.fleet)
        self.core = QuantumNetwork(np.random.default_rng(config.seed), config.loss, config.depolarize, config.eavesdrop)
        self.lock = threading.Lock()
        self.rejections = Rejections(log)
        # answers to qcomm ops by (holder, session, ref): a retransmitted request gets the
        # same answer instead of running twice (ops such as pair or measure are not idempotent)
        self.answered: OrderedDict[tuple[str, str, str], dict[str, Any]] = OrderedDict()

    def handle_ops(self, req: Request[qm.QnetRequest]) -> qm.QnetReply:
        body = req.body
        if body is None:
            raise RequestError("empty", "the query carries no QnetRequest")
        holder = parse_key(req.key).qubot
        if holder != body.holder:
            raise RequestError("holder-mismatch", f"key names {holder!r}, body says {body.holder!r}")
        ops = [op.model_dump(mode="json") for op in body.ops]
        with self.lock:
            try:
                results = self.core.run_ops(body.holder, ops)
            except QnetError as exc:
                raise RequestError(exc.reason, exc.detail) from None
        return qm.QnetReply(
            holder=body.holder, session=body.session, results=[qm.QnetOpResult.model_validate(r) for r in results]
        )

    def relay(self, key: str, payload: bytes) -> tuple[str, m.QcommMessage] | None:
        """One `qtx` sample in, the `qrx` message to put out (None when refused)."""
        try:
            parsed = parse_key(key)
            msg = decode(payload, m.QcommMessage)
            if (msg.sender, msg.receiver) != (parsed.sender, parsed.receiver):
                raise DecodeError(
                    "addr-mismatch",
                    f"key says {parsed.sender}->{parsed.receiver}, message says {msg.sender}->{msg.receiver}",
                )
            qubits = msg.body.get("qubits")
            if not isinstance(qubits, list) or len(qubits) > 100_000:
                raise DecodeError("bad-qubits", "body.qubits must be a list of at most 100000 qubits")
            with self.lock:
                out = self.core.transmit(msg.sender, msg.receiver, qubits)
        except (DecodeError, BadKey, QnetError) as exc:
            reason = getattr(exc, "reason", "bad-key")
            self.rejections.add(reason, key, str(exc))
            return None
        body = {k: v for k, v in msg.body.items() if k != "qubits"}
        body["qubits"] = out
        fwd = msg.model_copy(update={"channel": QUANTUM_RX, "body": body, "stamp_ns": m.now_ns()})
        return self.keys.qcomm(msg.sender, msg.receiver, QUANTUM_RX), fwd

    def ops_message(self, key: str, payload: bytes) -> tuple[str, m.QcommMessage] | None:
        """A holder's ops as a QcommMessage to `qnet` (how robot executors reach qnet: they
        only exchange messages); the answer goes back on `qcomm/qnet/<holder>/<reply>`
        with the same session, body `{ref, results}` or `{ref, error, detail}`."""
        try:
            parsed = parse_key(key)
            msg = decode(payload, m.QcommMessage)
            if msg.sender != parsed.sender:
                raise DecodeError("addr-mismatch", f"key says {parsed.sender}, message says {msg.sender}")
            reply_channel = str(msg.body.get("reply") or "qnet.reply")
            reply_key = self.keys.qcomm("qnet", msg.sender, reply_channel)
            ops = [qm.QnetOp.model_validate(op).model_dump(mode="json") for op in msg.body.get("ops") or []]
            if not ops:
                raise DecodeError("bad-ops", "body.ops must be a non-empty list of QnetOp")
        except (DecodeError, BadKey, ValueError) as exc:
            self.rejections.add(getattr(exc, "reason", "bad-ops"), key, str(exc)[:300])
            return None
        ref = msg.body.get("ref")
        memo = (msg.sender, msg.session, str(ref)) if ref is not None else None
        with self.lock:
            cached = self.answered.get(memo) if memo else None
            if cached is not None:
                body = cached
            else:
                body = {"ref": ref}
                try:
                    body["results"] = [
                        qm.QnetOpResult.model_validate(r).model_dump(mode="json")
                        for r in self.core.run_ops(msg.sender, ops)
                    ]
                except QnetError as exc:
                    self.rejections.add(exc.reason, key, exc.detail)
                    body.update(error=exc.reason, detail=exc.detail)
                if memo:
                    self.answered[memo] = body
                    while len(self.answered) > 10_000:
                        self.answered.popitem(last=False)
        out = m.QcommMessage(
            sender="qnet",
            receiver=msg.sender,
            channel=reply_channel,
            session=msg.session,
            seq=msg.seq,
            stamp_ns=m.now_ns(),
            body=body,
        )
        return reply_key, out

    def state(self, seq: int) -> qm.QnetState:
        with self.lock:
            live = self.core.live()
            counters = self.core.counters.as_dict()
        return qm.QnetState(
            seq=seq,
            stamp_ns=m.now_ns(),
            fleet=self.config.fleet,
            loss=self.config.loss,
            depolarize=self.config.depolarize,
            eavesdrop=list(self.config.eavesdrop) if self.config.eavesdrop else None,
            live_qubits=live,
            counters=counters,
            rejected=self.rejections.snapshot(),
        )


def run_qnet(config: QnetConfig, mesh: MeshOptions, stop: StopFlag) -> int:
    init_zenoh_logging()
    service = QnetService(config)
    keys = service.keys
    samples: queue.Queue[tuple[str, bytes] | None] = queue.Queue(maxsize=10_000)

    def on_sample(sample: Any) -> None:  # zenoh thread: hand over, never block
        try:
            samples.put_nowait((str(sample.key_expr), bytes(sample.payload.to_bytes())))
        except queue.Full:
            service.rejections.add("overload", str(sample.key_expr), "relay queue full, qubits dropped")

    session = open_when_reachable(mesh, stop, log.warning)
    if session is None:
        return 0
    with session:

        def relay_worker() -> None:
            while (item := samples.get()) is not None:
                key = item[0]
                try:  # one message that fails must not stop the relay: counted, logged once
                    out = service.ops_message(*item) if key.split("/")[4] == "qnet" else service.relay(*item)
                    if out is not None:
                        session.put(out[0], encode(out[1]), encoding=ENCODING)
                except Exception as exc:
                    service.rejections.add("handler-failed", key, f"{type(exc).__name__}: {exc}")

        worker = threading.Thread(target=relay_worker, name="qnet relay", daemon=True)
        worker.start()
        sub = session.declare_subscriber(keys.all_quantum_tx, on_sample)
        sub_ops = session.declare_subscriber(keys.qcomm_to("qnet"), on_sample)
        server = QueryServer(session, keys.all_qnet_ops, service.handle_ops, qm.QnetRequest, service.rejections)
        token = session.liveliness().declare_token(keys.qnet_token)
        eve = ",".join(config.eavesdrop) if config.eavesdrop else "none"
        log.info(
            "qnet up (%s) loss=%g depolarize=%g eavesdrop=%s seed=%s",
            describe(mesh),
            config.loss,
            config.depolarize,
            eve,
            config.seed,
        )
        print(f"qnet ready loss={config.loss:g} depolarize={config.depolarize:g} eavesdrop={eve}", flush=True)
        seq = 0
        try:
            while not stop.wait(1.0):
                publish(session, keys.qnet_state, service.state(seq))
                seq += 1
        finally:
            log.info("qnet stopping on %s", stop.signal_name or "request")
            samples.put(None)
            worker.join(timeout=2)
            sub.undeclare()
            sub_ops.undeclare()
            server.close()
            token.undeclare()
    return 0


# ---- the process: `python -m qubot_fleet.nodes.qnet` (or `qubot-fleet qnet`) ----------------

FLAGS = {"loss": "--loss", "depolarize": "--depolarize", "eavesdrop": "--eavesdrop", "seed": "--seed"}


def run(args: argparse.Namespace) -> int:
    try:
        config = QnetConfig(
            fleet=args.fleet, loss=args.loss, depolarize=args.depolarize, eavesdrop=args.eavesdrop, seed=args.seed
        )
    except ValidationError as exc:
        raise usage_error(exc, FLAGS) from None
    return run_qnet(config, options_from_args(args), StopFlag())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fleet", default="default", help="fleet name (default: default)")
    parser.add_argument(
        "--loss",
        type=probability,
        default=0.0,
        metavar="P",
        help="probability that a qubit in the quantum channel is lost (default 0)",
    )
    parser.add_argument(
        "--depolarize",
        type=probability,
        default=0.0,
        metavar="P",
        help="depolarizing probability per channel qubit and per Bell pair (default 0)",
    )
    parser.add_argument(
        "--eavesdrop",
        default=None,
        metavar="FROM,TO",
        help="put an intercept-resend eavesdropper on the link between two qubots",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of qnet's random numbers")
    add_mesh_arguments(parser)


def main(argv: list[str] | None = None) -> int:
    return run_main("qnet", "the simulated quantum network: qubit relay, Bell-pair source", add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
