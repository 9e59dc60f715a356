"""`qkd`: BB84 between two qubots, over qnet's quantum channel and classical messages.

The task's qubot is Alice (the `Qkd` executor); the peer is Bob (the `Bb84Responder`,
which answers whatever task the peer is running).  Every step is a message:

    Alice -> qnet (qtx)                     prepared qubits, in chunks
    qnet  -> Bob  (qrx)                     after loss, noise and any eavesdropper
    Bob   -> Alice bb84.bases               Bob's random bases (and which qubits arrived)
    Alice -> Bob   bb84.sift                Alice's bases and the QBER sample positions
    Bob   -> Alice bb84.sample              Bob's bits at the sample
    Alice -> Bob   bb84.abort | bb84.ec     QBER above 11%: stop; else start BBBSS
    Bob  <-> Alice bb84.ask / bb84.ans      block and sub-block parities (Bob corrects)
    Bob   -> Alice bb84.ecdone              SHA-256 of Bob's corrected key, bits leaked
    Alice -> Bob   bb84.pa                  Toeplitz seed and final length
    Bob   -> Alice bb84.done                digest of Bob's final key
Both keep the final key in their communication QCU's key store (comms_keys.keystore).
The methods are named in comms_keys.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from qubot_fleet.qnet_core import bb84_states, measure_bb84
from qubot_fleet.quantum.protocols import QBER_ABORT
from qubot_fleet.robot.comms_keys import (
    EC_PASSES, as_bits, bits_to_hex, block_parities, blocks, final_length, first_block_size,
    key_digest, keystore, parity_of, permutation, sample_indices, toeplitz_hash,
)
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Estimate, Executor, Incoming, Outgoing, Responder, Step, TaskContext
from qubot_fleet.robot.tasks.comms_teleport import accept, signed

__all__ = ["Qkd", "Bb84Responder", "pack", "unpack"]

BB84 = bb84_states()
CHUNK = 2000  # qubits per quantum-channel message (about 90 kB of JSON)
SAMPLE_FRACTION = 0.25
TIMEOUT_S = 30.0  # no answer from the peer for this long: the task fails
MAX_PASSES = 24  # BBBSS passes at most: beyond EC_PASSES, go on until CLEAN_PASSES in a row find nothing
CLEAN_PASSES = 3
RESEND_S = 1.0  # no answer for this long: send the last messages again (the mesh may drop
# samples, e.g. while links come up); the peer recognises repeats and answers them again


def pack(bits: np.ndarray) -> str:
    return bits_to_hex(np.asarray(bits, dtype=np.int64))


def unpack(text: str, n: int) -> np.ndarray:
    raw = np.frombuffer(bytes.fromhex(text), dtype=np.uint8)
    bits = np.unpackbits(raw)[:n].astype(np.int64)
    if bits.size != n:
        raise ValueError(f"expected {n} packed bits, got {bits.size}")
    return bits


def sifted_positions(a_bases: np.ndarray, b_bases: np.ndarray, arrived: np.ndarray) -> np.ndarray:
    return np.flatnonzero((a_bases == b_bases) & arrived)


class Qkd(Executor):
    """Alice's side of BB84; the result names sifted length, QBER, final length, aborted."""

    kind = "qkd"

    def __init__(self, ctx: TaskContext, params: dict[str, Any]) -> None:
        super().__init__(ctx, params)
        self.peer = str(params["peer"])
        if self.peer == ctx.qubot_id:
            raise ValueError("params.peer must be another qubot, not this one")
        self.n = int(params.get("bits", 1024))
        rng = ctx.robot.task_rng
        self.rng = rng
        self.bits = rng.integers(2, size=self.n)
        self.bases = rng.integers(2, size=self.n)
        self.phase = "sent"
        self.last_heard = time.monotonic()
        self.key: np.ndarray | None = None
        self.leaked = 0
        self.result: dict[str, Any] = {"peer": self.peer, "bits": self.n,
                                       "authenticated": keystore(ctx.robot).get(self.peer) is not None}
        self.last_sent: list[Outgoing] = []
        self.last_resend = time.monotonic()
        self.answers: dict[int, list[int]] = {}  # EC round -> parities sent (a repeat leaks nothing new)
        self.resent = 0

    @classmethod
    def estimate(cls, robot: Qubot, params: dict[str, Any]) -> Estimate:
        return Estimate(start=None, work=10.0 + int(params.get("bits", 1024)) / 500.0)

    def _send(self, channel: str, body: dict[str, Any], keep: bool = False) -> None:
        # The discussion is authenticated under an earlier key with the peer, if any (key
        # renewal); the qubits themselves go through qnet and carry no MAC.
        out = (Outgoing(self.peer, channel, self.ctx.task_id, body) if channel == "qtx" else
               signed(self.ctx.robot, self.ctx.qubot_id, self.peer, channel, self.ctx.task_id, body))
        if not keep:
            self.last_sent = []
        self.last_sent.append(out)
        self.ctx.outbox.append(out)

    def start(self) -> None:
        chunks = max(1, -(-self.n // CHUNK))
        for c in range(chunks):
            lo, hi = c * CHUNK, min(self.n, (c + 1) * CHUNK)
            states = BB84[self.bits[lo:hi], self.bases[lo:hi]]  # protocols.bb84_prepare's states
            qubits = [[[float(x.real), float(x.imag)] for x in amps] for amps in states]
            self._send("qtx", {"proto": "bb84", "qubits": qubits, "chunk": c, "chunks": chunks,
                               "offset": lo, "n": self.n}, keep=c > 0)

    def tick(self) -> Step:
        while self.ctx.inbox:
            msg = self.ctx.inbox.popleft()
            if msg.sender != self.peer or not accept(self.ctx.robot, self.ctx.qubot_id, msg)[0]:
                continue
            self.last_heard = time.monotonic()
            try:
                step = self._on(msg)
            except (KeyError, ValueError, TypeError, IndexError) as exc:
                return Step.fail(f"bad {msg.channel} message from {self.peer}: {exc}")
            if step is not None:
                return step
        now = time.monotonic()
        if now - self.last_heard > TIMEOUT_S:
            why = f"peer {self.peer} did not answer within {TIMEOUT_S:g} s (phase {self.phase})"
            if self.result["authenticated"]:
                # the peer may have lost our key (a restart): forget it, so the next run
                # bootstraps a fresh one over the mesh's own (TLS) authentication
                keystore(self.ctx.robot).forget(self.peer)
                why += f"; forgot the key shared with {self.peer}, the next qkd starts afresh"
            return Step.fail(why)
        if now - max(self.last_heard, self.last_resend) > RESEND_S and self.last_sent:
            self.ctx.outbox.extend(self.last_sent)
            self.last_resend = now
            self.resent += 1
        return Step()

    def _on(self, msg: Incoming) -> Step | None:
        body = msg.body
        if msg.channel == "bb84.bases" and self.phase == "sent":
            b_bases = unpack(body["bases"], self.n)
            arrived = unpack(body["arrived"], self.n).astype(bool)
            self.sifted = sifted_positions(self.bases, b_bases, arrived)
            self.sample = sample_indices(self.rng, self.sifted.size, SAMPLE_FRACTION)
            self.result.update(arrived=int(arrived.sum()), sifted_length=int(self.sifted.size),
                               sample_size=int(self.sample.size))
            self._send("bb84.sift", {"bases": pack(self.bases), "sample": self.sample.tolist()})
            self.phase = "sifted"
            return Step(progress={"phase": "sifted", "sifted_length": int(self.sifted.size)})
        if msg.channel == "bb84.sample" and self.phase == "sifted":
            theirs = as_bits(body["bits"])
            mine = self.bits[self.sifted[self.sample]]
            qber = float(np.mean(mine != theirs)) if mine.size else 1.0
            self.result["qber"] = round(qber, 6)
            keep = np.setdiff1d(np.arange(self.sifted.size), self.sample)
            self.key = self.bits[self.sifted[keep]]
            if qber > QBER_ABORT or self.key.size == 0:
                reason = f"QBER {qber:.3f} above {QBER_ABORT}" if qber > QBER_ABORT else "no key bits left"
                self._send("bb84.abort", {"reason": reason})
                return Step.complete(self._final(aborted=True, reason=reason))
            self.seed = int(self.rng.integers(2**62))
            self.k1 = first_block_size(qber, self.key.size)
            self._send("bb84.ec", {"qber": qber, "seed": self.seed, "k1": self.k1, "passes": EC_PASSES})
            self.phase = "ec"
            return Step(progress={"phase": "error correction", "qber": round(qber, 6)})
        if msg.channel == "bb84.ask" and self.phase == "ec":
            assert self.key is not None
            rnd = int(body["round"])
            answers = self.answers.get(rnd)
            if answers is None:
                answers = []
                for p, lo, hi in body["ranges"]:
                    answers.append(parity_of(self.key, permutation(self.seed, int(p), self.key.size), int(lo), int(hi)))
                self.leaked += len(answers)
                self.answers[rnd] = answers
            self._send("bb84.ans", {"parities": answers, "round": rnd})
            return None
        if msg.channel == "bb84.ecdone" and self.phase == "ec":
            assert self.key is not None
            self.result["leaked_bits"] = self.leaked
            self.result["error_correction"] = "BBBSS parity bisection"
            if body.get("digest") != key_digest(self.key):
                reason = "error correction left the keys different"
                self._send("bb84.abort", {"reason": reason})
                return Step.complete(self._final(aborted=True, reason=reason))
            m = final_length(self.key.size, self.result["qber"], self.leaked)
            if m <= 0:
                reason = f"privacy amplification leaves no key ({self.key.size} bits, {self.leaked} leaked)"
                self._send("bb84.abort", {"reason": reason})
                return Step.complete(self._final(aborted=True, reason=reason))
            seed_bits = self.rng.integers(2, size=self.key.size + m - 1)
            self.final = toeplitz_hash(self.key, seed_bits, m)
            self.key_id = f"{self.ctx.task_id}-{self.ctx.attempt}"
            self._send("bb84.pa", {"seed": pack(seed_bits), "seed_len": int(seed_bits.size), "m": m, "key_id": self.key_id})
            self.phase = "pa"
            return None
        if msg.channel == "bb84.done" and self.phase == "pa":
            digest = key_digest(self.final)
            self.peer_digest = str(body.get("digest"))
            if self.peer_digest != digest:
                return Step.fail("peer's final key differs after privacy amplification")
            keystore(self.ctx.robot).put(self.peer, self.key_id, np.packbits(self.final.astype(np.uint8)).tobytes())
            return Step.complete(self._final(aborted=False))
        if msg.channel == "bb84.abort":
            return Step.complete(self._final(aborted=True, reason=f"peer aborted: {body.get('reason')}"))
        return None

    def _final(self, aborted: bool, reason: str | None = None) -> dict[str, Any]:
        res = dict(self.result)
        res.update(aborted=aborted, privacy_amplification="Toeplitz hashing", resent=self.resent)
        res.setdefault("qber", None)
        if aborted:
            res.update(final_length=0, key_length=0, reason=reason)
        else:
            res.update(final_length=int(self.final.size), key_length=int(self.final.size), key_id=self.key_id,
                       key_digest=key_digest(self.final)[:16], peer_key_digest=self.peer_digest[:16],
                       keys_equal=self.peer_digest == key_digest(self.final))
        return res

    def cancel(self) -> None:
        self._send("bb84.abort", {"reason": "canceled"})


class _BobSession:
    def __init__(self, n: int, chunks: int) -> None:
        self.n = n
        self.chunks = chunks
        self.got: set[int] = set()
        self.bases = np.zeros(n, dtype=np.int64)
        self.bits = np.zeros(n, dtype=np.int64)
        self.arrived = np.zeros(n, dtype=bool)
        self.key: np.ndarray | None = None
        self.started = time.monotonic()
        self.last_reply: list[Outgoing] = []  # sent again when Alice repeats herself
        self.phase = "receiving"
        self.round = 0
        self.clean = 0  # passes in a row that found no error

    def clean_after(self, fixed: int) -> int:
        self.clean = self.clean + 1 if fixed == 0 else 0
        return self.clean


def _shared_state(robot: Qubot) -> dict[str, dict]:
    comm = robot.mqcu.communication
    state = getattr(comm, "bb84", None)
    if not isinstance(state, dict):
        # its own random stream (Bob's bases), so answering BB84 never shifts the draws of
        # whatever task the robot is running
        state = {"sessions": {}, "finished": {}, "rng": np.random.default_rng([int(robot.seed), 0xBB84])}
        comm.bb84 = state
    return state


class Bb84Responder(Responder):
    """Bob's side: measures what arrives, answers sifting, corrects his key, stores it."""

    def __init__(self, qubot_id: str, robot: Qubot) -> None:
        super().__init__(qubot_id, robot)
        # Registered for two channel prefixes (qrx: the qubits, bb84.: the talk), so the
        # runtime makes two instances: they share one state kept with the robot's
        # communication QCU.
        shared = _shared_state(robot)
        self.sessions: dict[tuple[str, str], _BobSession] = shared["sessions"]
        self.finished: dict[tuple[str, str], list[Outgoing]] = shared["finished"]  # last answer of ended sessions
        self.rng: np.random.Generator = shared["rng"]

    def handle(self, message: Incoming, outbox: list[Outgoing]) -> None:
        key = (message.sender, message.session)
        try:
            self._handle(key, message, outbox)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            self.sessions.pop(key, None)
            outbox.append(signed(self.robot, self.qubot_id, message.sender, "bb84.abort", message.session,
                                 {"reason": f"bad {message.channel}: {exc}"}))
        # forget sessions nobody finished
        for k in [k for k, s in self.sessions.items() if time.monotonic() - s.started > 600]:
            del self.sessions[k]
        while len(self.finished) > 1000:
            self.finished.pop(next(iter(self.finished)))

    def _handle(self, key: tuple[str, str], msg: Incoming, outbox: list[Outgoing]) -> None:
        body, ch = msg.body, msg.channel
        if ch != "qrx" and not accept(self.robot, self.qubot_id, msg)[0]:
            return  # logged and counted by accept
        if key in self.finished:  # a repeat after the end: answer as before
            if ch != "bb84.abort":
                outbox.extend(self.finished[key])
            return
        s = self.sessions.get(key)
        fresh: list[Outgoing] = []

        def reply(channel: str, payload: dict[str, Any]) -> None:
            out = signed(self.robot, self.qubot_id, msg.sender, channel, msg.session, payload)
            fresh.append(out)
            outbox.append(out)

        def again() -> None:
            assert s is not None
            outbox.extend(s.last_reply)

        self._dispatch(key, s, msg, reply, again)
        s = self.sessions.get(key)
        if fresh and s is not None:
            s.last_reply = fresh
        elif fresh and key in self.finished:
            self.finished[key] = fresh

    def _dispatch(self, key: tuple[str, str], s: "_BobSession | None", msg: Incoming, reply: Any, again: Any) -> None:
        body, ch = msg.body, msg.channel
        if ch == "qrx":
            if body.get("proto", "bb84") != "bb84":
                return  # qubits of another protocol
            if s is None:
                n = int(body["n"])
                if not 1 <= n <= 1_000_000:
                    raise ValueError(f"n out of range: {n}")
                s = self.sessions[key] = _BobSession(n, int(body["chunks"]))
            chunk = int(body["chunk"])
            if chunk in s.got:
                if len(s.got) == s.chunks:
                    again()
                return
            off, qubits = int(body["offset"]), body["qubits"]
            if not (0 <= off and off + len(qubits) <= s.n):
                raise ValueError(f"chunk at {off} of {len(qubits)} qubits exceeds n={s.n}")
            bases = self.rng.integers(2, size=len(qubits))
            s.bases[off:off + len(qubits)] = bases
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
            again()
        elif ch == "bb84.sift":
            s.phase = "sifted"
            a_bases = unpack(body["bases"], s.n)
            s.sifted = sifted_positions(a_bases, s.bases, s.arrived)
            sample = np.asarray(body["sample"], dtype=np.int64)
            reply("bb84.sample", {"bits": s.bits[s.sifted[sample]].tolist()})
            keep = np.setdiff1d(np.arange(s.sifted.size), sample)
            s.key = s.bits[s.sifted[keep]].copy()
        elif ch == "bb84.ec" and s.phase != "sifted":
            again()
        elif ch == "bb84.ec" and s.key is not None:
            s.phase = "ec"
            s.seed, s.passes, s.k = int(body["seed"]), int(body["passes"]), int(body["k1"])
            s.leaked = 0
            s.round = 0
            self._start_pass(s, 0, reply)
        elif ch == "bb84.ans" and s.key is not None:
            if int(body.get("round", -1)) != s.round or s.phase != "ec":
                again()  # an answer we already used: our next ask was lost, send it again
                return
            self._on_answers(s, [int(x) for x in body["parities"]], reply)
        elif ch == "bb84.pa" and s.key is not None:
            seed_bits = unpack(body["seed"], int(body["seed_len"]))
            final = toeplitz_hash(s.key, seed_bits, int(body["m"]))
            del self.sessions[key]
            self.finished[key] = []
            reply("bb84.done", {"digest": key_digest(final)})  # under the old key, as Alice checks it
            keystore(self.robot).put(msg.sender, str(body["key_id"]), np.packbits(final.astype(np.uint8)).tobytes())
            import logging

            logging.getLogger("qubot_fleet.comms").info(
                "qkd key %s with %s: %d bits, digest %s", body["key_id"], msg.sender, final.size, key_digest(final)[:16])
        elif ch == "bb84.abort":
            del self.sessions[key]
            self.finished[key] = []

    # -- BBBSS, Bob drives: ask Alice's parities, bisect mismatched blocks, flip ----------
    def _start_pass(self, s: _BobSession, p: int, reply: Any) -> None:
        assert s.key is not None
        s.pass_no = p
        s.perm = permutation(s.seed, p, s.key.size)
        size = min(s.key.size, s.k << min(p, 2))
        s.asked = [(lo, hi) for lo, hi in blocks(s.key.size, size)]
        s.searching = False
        s.fixed = 0
        self._ask(s, reply)

    def _ask(self, s: _BobSession, reply: Any) -> None:
        s.round += 1
        reply("bb84.ask", {"round": s.round, "ranges": [[s.pass_no, lo, hi] for lo, hi in s.asked]})

    def _on_answers(self, s: _BobSession, parities: list[int], reply: Any) -> None:
        assert s.key is not None
        if len(parities) != len(s.asked):
            raise ValueError(f"{len(parities)} parities for {len(s.asked)} ranges")
        s.leaked += len(parities)
        nxt: list[tuple[int, int]] = []
        if not s.searching:  # block parities: bisect the odd ones
            for (lo, hi), pa in zip(s.asked, parities):
                if pa != parity_of(s.key, s.perm, lo, hi):
                    nxt.append((lo, hi))
            s.active = nxt
        else:  # first-half parities of the active searches
            for (lo, hi), half, pa in zip(s.active, s.asked, parities):
                mid = half[1]
                nxt.append((lo, mid) if pa != parity_of(s.key, s.perm, lo, mid) else (mid, hi))
            s.active = nxt
        still = []
        for lo, hi in s.active:
            if hi - lo == 1:
                s.key[s.perm[lo]] ^= 1
                s.fixed += 1
            else:
                still.append((lo, hi))
        s.active = still
        if s.active:
            s.searching = True
            s.asked = [(lo, (lo + hi) // 2) for lo, hi in s.active]
            self._ask(s, reply)
        elif s.pass_no + 1 < s.passes or (s.clean_after(s.fixed) < CLEAN_PASSES and s.pass_no + 1 < MAX_PASSES):
            self._start_pass(s, s.pass_no + 1, reply)
        else:
            s.phase = "corrected"
            reply("bb84.ecdone", {"digest": key_digest(s.key), "leaked": s.leaked})
