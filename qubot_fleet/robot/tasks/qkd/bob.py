"""Bob's side of BB84 (`qkd`): measure what arrives, answer sifting, correct, store the key.

A responder: it answers whatever task its qubot is running.  It drives Cascade
(robot.tasks.qkd.cascade: it asks Alice for parities, bisects, flips, backtracks), and it answers a repeated
message with its remembered answer, so Alice's retransmissions are safe.  The protocol
is described in `alice`, the methods in `keys`, `cascade`, `auth` and `finite_key`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from qubot_fleet.quantum.channel import measure_bb84
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Incoming, Outgoing, Responder
from qubot_fleet.robot.tasks.qkd import auth
from qubot_fleet.robot.tasks.qkd.cascade import CascadeBob
from qubot_fleet.robot.tasks.qkd.keys import (
    AUTH_BITS,
    keep_key,
    keystore,
    pack,
    qkd_state,
    sifted_positions,
    toeplitz_hash,
    unpack,
)

__all__ = ["Bb84Responder"]

log = logging.getLogger("qubot_fleet.comms")


class _BobSession:
    def __init__(self, alice: str, bob: str, session: str, n: int, chunks: int) -> None:
        self.transcript = auth.Transcript(["bb84", alice, bob, session, n])  # as Alice's
        self.tag_keys: tuple[int, int, int] | None = None  # r, Alice's pad, Bob's pad
        self.n = n
        self.chunks = chunks
        self.got: set[int] = set()
        self.bases = np.zeros(n, dtype=np.int64)
        self.bits = np.zeros(n, dtype=np.int64)
        self.arrived = np.zeros(n, dtype=bool)
        self.sifted = np.zeros(0, dtype=np.int64)  # positions both measured in the same basis
        self.key: np.ndarray | None = None
        self.started = time.monotonic()
        self.last_reply: list[Outgoing] = []  # sent again when Alice repeats herself
        self.phase = "receiving"
        self.round = 0
        self.cascade: CascadeBob | None = None


@dataclass
class BobShared:
    """What the two responder instances of one qubot share (see Bb84Responder)."""

    sessions: dict[tuple[str, str], _BobSession]
    finished: dict[tuple[str, str], list[Outgoing]]  # last answer of ended sessions
    rng: np.random.Generator


def _shared_state(robot: Qubot) -> BobShared:
    state = qkd_state(robot)
    if state.bob is None:
        # its own random stream (Bob's bases), so answering BB84 never shifts the draws of
        # whatever task the robot is running
        state.bob = BobShared({}, {}, np.random.default_rng([int(robot.seed), 0xBB84]))
    return state.bob


class Bb84Responder(Responder):
    """Bob's side: measures what arrives, answers sifting, corrects his key, stores it."""

    def __init__(self, qubot_id: str, robot: Qubot) -> None:
        super().__init__(qubot_id, robot)
        # Registered for two channel prefixes (qrx: the qubits, bb84.: the talk), so the
        # runtime makes two instances: they share one state kept with the robot's
        # communication QCU.
        shared = _shared_state(robot)
        self.sessions = shared.sessions
        self.finished = shared.finished
        self.rng = shared.rng

    def handle(self, message: Incoming, outbox: list[Outgoing]) -> None:
        key = (message.sender, message.session)
        try:
            self._handle(key, message, outbox)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            self.sessions.pop(key, None)
            outbox.append(
                Outgoing(message.sender, "bb84.abort", message.session, {"reason": f"bad {message.channel}: {exc}"})
            )
        # forget sessions nobody finished
        for k in [k for k, s in self.sessions.items() if time.monotonic() - s.started > 600]:
            del self.sessions[k]
        while len(self.finished) > 1000:
            self.finished.pop(next(iter(self.finished)))

    def _handle(self, key: tuple[str, str], msg: Incoming, outbox: list[Outgoing]) -> None:
        if key in self.finished:  # a repeat after the end: answer as before
            if msg.channel != "bb84.abort":
                outbox.extend(self.finished[key])
            return
        s = self.sessions.get(key)
        fresh: list[Outgoing] = []

        def reply(channel: str, payload: dict[str, Any], record: bool = True) -> None:
            live = self.sessions.get(key)
            if record and live is not None and channel != "bb84.abort":
                live.transcript.add(self.qubot_id, channel, payload)
            out = Outgoing(msg.sender, channel, msg.session, payload)
            fresh.append(out)
            outbox.append(out)

        def again(session: _BobSession) -> None:  # Alice repeated herself: answer as last time
            outbox.extend(session.last_reply)

        self._dispatch(key, s, msg, reply, again)
        s = self.sessions.get(key)
        if fresh and s is not None:
            s.last_reply = fresh
        elif fresh and key in self.finished:
            self.finished[key] = fresh

    def _dispatch(self, key: tuple[str, str], s: _BobSession | None, msg: Incoming, reply: Any, again: Any) -> None:
        body, ch = msg.body, msg.channel
        if ch == "qrx":
            if body.get("proto", "bb84") != "bb84":
                return  # qubits of another protocol
            if s is None:
                n = int(body["n"])
                if not 1 <= n <= 1_000_000:
                    raise ValueError(f"n out of range: {n}")
                s = self.sessions[key] = _BobSession(msg.sender, self.qubot_id, msg.session, n, int(body["chunks"]))
            chunk = int(body["chunk"])
            if chunk in s.got:
                if len(s.got) == s.chunks:
                    again(s)
                return
            off, qubits = int(body["offset"]), body["qubits"]
            if not (off >= 0 and off + len(qubits) <= s.n):
                raise ValueError(f"chunk at {off} of {len(qubits)} qubits exceeds n={s.n}")
            bases = self.rng.integers(2, size=len(qubits))
            s.bases[off : off + len(qubits)] = bases
            here = [i for i, q in enumerate(qubits) if q is not None]
            if here:
                amps = np.array([[complex(*qubits[i][0]), complex(*qubits[i][1])] for i in here])
                idx = off + np.asarray(here)
                s.bits[idx] = measure_bb84(amps, bases[here], self.rng)
                s.arrived[idx] = True
            s.got.add(chunk)
            if len(s.got) == s.chunks:
                s.phase = "measured"
                reply("bb84.bases", {"bases": pack(s.bases), "arrived": pack(s.arrived.astype(np.int64))})
            return
        if s is None:
            return
        if ch == "bb84.sift" and s.phase != "measured":
            again(s)
        elif ch == "bb84.sift":
            s.phase = "sifted"
            s.transcript.add(msg.sender, ch, body)
            ref = body.get("auth")
            if not isinstance(ref, dict):
                self._end(
                    key, reply, {"reason": "unauthenticated session refused: bb84.sift names no authentication key"}
                )
                return
            try:
                material = (
                    keystore(self.robot).pool(msg.sender).reserve(str(ref["segment"]), int(ref["offset"]), AUTH_BITS)
                )
            except ValueError as exc:
                pool = keystore(self.robot).pool(msg.sender)
                held = {seg.segment_id: seg.used for seg in pool.segments}
                why: dict[str, Any] = {"reason": f"authentication refused: {exc}"}
                if str(ref["segment"]) in held:
                    why["used"] = {"segment": str(ref["segment"]), "used": held[str(ref["segment"])]}
                else:
                    why["missing"] = str(ref["segment"])
                self._end(key, reply, why)
                return
            r, pad_alice, pad_bob = (auth.bits_to_int(material[i : i + 64]) for i in (0, 64, 128))
            s.tag_keys = (r, pad_alice, pad_bob)
            a_bases = unpack(body["bases"], s.n)
            s.sifted = sifted_positions(a_bases, s.bases, s.arrived)
            sample = np.asarray(body["sample"], dtype=np.int64)
            reply("bb84.sample", {"bits": s.bits[s.sifted[sample]].tolist()})
            keep = np.setdiff1d(np.arange(s.sifted.size), sample)
            s.key = s.bits[s.sifted[keep]].copy()
        elif ch == "bb84.ec" and s.phase != "sifted":
            again(s)
        elif ch == "bb84.ec" and s.key is not None:
            s.transcript.add(msg.sender, ch, body)
            s.phase = "ec"
            sizes = [int(k) for k in body["sizes"]]
            if not 1 <= len(sizes) <= 64:
                raise ValueError(f"{len(sizes)} Cascade passes")
            s.cascade = CascadeBob(s.key, int(body["seed"]), sizes)
            s.round = 0
            self._ask(s, reply)
        elif ch == "bb84.ans" and s.key is not None:
            if int(body.get("round", -1)) != s.round or s.phase != "ec":
                again(s)  # an answer we already used: our next ask was lost, send it again
                return
            s.transcript.add(msg.sender, ch, body)
            if s.cascade is None:
                raise ValueError("parities before error correction began")
            s.cascade.receive([int(x) for x in body["parities"]])
            self._ask(s, reply)
        elif ch == "bb84.pa" and s.key is not None and s.tag_keys is not None:
            r, pad_alice, pad_bob = s.tag_keys
            s.transcript.add(msg.sender, ch, body)
            if str(body.get("tag")) != f"{s.transcript.tag(r, pad_alice):016x}":
                log.warning("qkd with %s: authentication failed, Alice's tag does not match; no key kept", msg.sender)
                self._end(
                    key,
                    reply,
                    {
                        "reason": f"authentication failed: {msg.sender}'s tag does not match the transcript "
                        "(a message was altered or forged on the classical channel); no key kept"
                    },
                )
                return
            verify = body["verify"]
            data = auth.bits_to_bytes(s.key)
            mine = [f"{auth.poly_hash(int(r, 16), data, s.key.size):016x}" for r in verify["keys"]]
            if not verify["keys"] or mine != list(verify["tags"]):
                log.info("qkd with %s: verification tags differ, no key kept", msg.sender)
                self._end(key, reply, {"reason": "verification tags differ: error correction left errors"})
                return
            seed_bits = unpack(body["seed"], int(body["seed_len"]))
            final = toeplitz_hash(s.key, seed_bits, int(body["m"]))
            done: dict[str, Any] = {"verified": True}
            s.transcript.add(self.qubot_id, "bb84.done", done)
            done["tag"] = f"{s.transcript.tag(r, pad_bob):016x}"
            self._end(key, reply, done, channel="bb84.done")
            keep_key(keystore(self.robot), msg.sender, str(body["key_id"]), final)
            log.info("qkd key %s with %s: %d bits", body["key_id"], msg.sender, final.size)
        elif ch == "bb84.abort":
            del self.sessions[key]
            self.finished[key] = []

    def _end(self, key: tuple[str, str], reply: Any, body: dict[str, Any], channel: str = "bb84.abort") -> None:
        """Finish the session with a last answer (repeated to any repeat of Alice's)."""
        self.sessions.pop(key, None)
        self.finished[key] = []
        reply(channel, body, record=False)

    # -- Cascade, Bob drives: ask Alice's parities, search, flip, backtrack (cascade) ------
    def _ask(self, s: _BobSession, reply: Any) -> None:
        if s.cascade is None:
            raise ValueError("a parity request before error correction began")
        if s.cascade.done:
            s.phase = "corrected"
            s.key = s.cascade.key.astype(np.int64)
            reply("bb84.ecdone", {"leaked": s.cascade.leaked, "rounds": s.cascade.rounds})
            return
        s.round += 1
        reply("bb84.ask", {"round": s.round, "ranges": [list(a) for a in s.cascade.asks]})
