"""`qkd`: BB84 between two qubots, over qnet's quantum channel and classical messages.

The task's qubot is Alice (the `Qkd` executor); the peer is Bob (the `Bb84Responder`,
which answers whatever task the peer is running).  Every step is a message:

    Alice -> qnet (qtx)                     prepared qubits, in chunks
    qnet  -> Bob  (qrx)                     after loss, noise and any eavesdropper
    Bob   -> Alice bb84.bases               Bob's random bases (and which qubits arrived)
    Alice -> Bob   bb84.sift                Alice's bases, the QBER sample positions, and which
                                            authentication bits the session uses
    Bob   -> Alice bb84.sample              Bob's bits at the sample
    Alice -> Bob   bb84.abort | bb84.ec     QBER above the tolerance or no key possible: stop; else correct
    Bob  <-> Alice bb84.ask / bb84.ans      block and sub-block parities (Bob corrects)
    Bob   -> Alice bb84.ecdone              error correction finished
    Alice -> Bob   bb84.pa                  verification: fresh GF(2^64) hash keys and the tags of
                                            Alice's key; Toeplitz seed and final length; Alice's
                                            Wegman-Carter tag of the whole transcript
    Bob   -> Alice bb84.done | bb84.abort   Bob kept the key, with his transcript tag; or why not

Authentication (auth, keys.AuthPool): the classical talk is one transcript, and each side
tags it once at the end with H_r(transcript) XOR pad, r and the pads (192 bits a session)
taken from secret bits both hold: the deployment's pre-shared secret first, then bits
kept from the previous session's key.  Neither keeps a key before the other's tag checked.
No hash or digest of a key crosses the channel but the short verification tags, whose
bits are counted as leaked.  The key length is the finite-key bound's (finite_key).
Both keep the final key in their communication QCU's key store (keys.keystore).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qubot_fleet.quantum.channel import bb84_states
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Estimate, Incoming, Outgoing, Step, TaskContext
from qubot_fleet.robot.tasks.conversation import Conversation
from qubot_fleet.robot.tasks.qkd import auth, cascade, finite_key
from qubot_fleet.robot.tasks.qkd.bob import Bb84Responder
from qubot_fleet.robot.tasks.qkd.keys import (
    AUTH_BITS,
    as_bits,
    keep_key,
    kept_bits,
    keystore,
    pack,
    sample_indices,
    sifted_positions,
    toeplitz_hash,
    unpack,
)
from qubot_fleet.tasks.params import QkdParams
from qubot_fleet.tasks.results import QkdResult

__all__ = ["Bb84Responder", "Qkd"]

BB84 = bb84_states()
CHUNK = 2000  # qubits per quantum-channel message (about 90 kB of JSON)
SAMPLE_FRACTION = 0.25
SCHEDULE = "original"  # Cascade's block sizes (cascade.block_sizes): few round trips, leak <= 1.2 n h(Q)


class Qkd(Conversation[QkdParams]):
    """Alice's side of BB84; the result names sifted length, QBER, final length, aborted."""

    params_type = QkdParams
    timeout_s = 30.0

    def __init__(self, ctx: TaskContext, params: QkdParams) -> None:
        super().__init__(ctx, params)
        self.n = params.bits
        self.eps_sec = params.epsilon_sec  # the qkd params model owns the defaults and the range
        self.eps_cor = params.epsilon_cor
        self.qber_tol = params.qber_tolerance  # Q_tol, fixed before any qubit is sent
        rng = ctx.robot.task_rng
        self.rng = rng
        self.bits = rng.integers(2, size=self.n)
        self.bases = rng.integers(2, size=self.n)
        self.phase = "sent"
        self.key: np.ndarray | None = None
        self.leaked = 0
        self.result: dict[str, Any] = {
            "peer": self.peer,
            "bits": self.n,
            "authenticated": False,
            "epsilon_sec": self.eps_sec,
            "epsilon_cor": self.eps_cor,
            "qber_tolerance": self.qber_tol,
        }
        self.answers: dict[int, list[int]] = {}  # EC round -> parities sent (a repeat leaks nothing new)
        # Wegman-Carter: the classical talk is one transcript, tagged at the end by each side
        self.transcript = auth.Transcript(["bb84", ctx.qubot_id, self.peer, self.session, self.n])
        self.refusal: str | None = None
        self.pool = keystore(ctx.robot).pool(self.peer)
        taken = self.pool.take(AUTH_BITS)
        if taken is None:
            self.refusal = (
                f"no authentication key shared with {self.peer}: {self.pool.available} unused bits, "
                f"{AUTH_BITS} needed (give both qubots a pre-shared secret: --qkd-secret FILE or "
                f"QUBOT_FLEET_QKD_SECRET)"
            )
        else:
            self.segment, offset, material = taken
            self.r, self.pad_alice, self.pad_bob = (auth.bits_to_int(material[i : i + 64]) for i in (0, 64, 128))
            self.result.update(authenticated=True, auth_segment=self.segment, auth_bits_used=AUTH_BITS)
            self.auth_ref = {"segment": self.segment, "offset": offset}

    @classmethod
    def estimate(cls, robot: Qubot, params: QkdParams) -> Estimate:
        return Estimate(start=None, work=10.0 + params.bits / 500.0)

    def _send(self, channel: str, body: dict[str, Any], keep: bool = False, record: bool = True) -> None:
        # The classical talk enters the transcript the tags authenticate (qubits do not:
        # they go through qnet; an abort ends the session whoever sent it).
        if record and channel not in ("qtx", "bb84.abort"):
            self.transcript.add(self.ctx.qubot_id, channel, body)
        self._out(Outgoing(self.peer, channel, self.session, body), keep)

    def _heard(self, msg: Incoming) -> None:
        self.transcript.add(msg.sender, msg.channel, msg.body)

    def tick(self) -> Step:
        if self.refusal is not None:
            return self._failed(self.refusal)
        return super().tick()

    def start(self) -> None:
        if self.refusal is not None:
            return
        chunks = max(1, -(-self.n // CHUNK))
        for c in range(chunks):
            lo, hi = c * CHUNK, min(self.n, (c + 1) * CHUNK)
            states = BB84[self.bits[lo:hi], self.bases[lo:hi]]  # protocols.bb84_prepare's states
            qubits = [[[float(x.real), float(x.imag)] for x in amps] for amps in states]
            self._send(
                "qtx",
                {"proto": "bb84", "qubits": qubits, "chunk": c, "chunks": chunks, "offset": lo, "n": self.n},
                keep=c > 0,
            )

    def _accepts(self, msg: Incoming) -> bool:
        return msg.sender == self.peer

    def _on(self, msg: Incoming) -> Step | None:
        body = msg.body
        if msg.channel == "bb84.bases" and self.phase == "sent":
            self._heard(msg)
            b_bases = unpack(body["bases"], self.n)
            arrived = unpack(body["arrived"], self.n).astype(bool)
            self.sifted = sifted_positions(self.bases, b_bases, arrived)
            self.sample = sample_indices(self.rng, self.sifted.size, SAMPLE_FRACTION)
            self.result.update(
                arrived=int(arrived.sum()), sifted_length=int(self.sifted.size), sample_size=int(self.sample.size)
            )
            self._send("bb84.sift", {"bases": pack(self.bases), "sample": self.sample.tolist(), "auth": self.auth_ref})
            self.phase = "sifted"
            return Step(progress={"phase": "sifted", "sifted_length": int(self.sifted.size)})
        if msg.channel == "bb84.sample" and self.phase == "sifted":
            self._heard(msg)
            theirs = as_bits(body["bits"])
            mine = self.bits[self.sifted[self.sample]]
            qber = float(np.mean(mine != theirs)) if mine.size else 1.0
            self.result["qber"] = round(qber, 6)
            keep = np.setdiff1d(np.arange(self.sifted.size), self.sample)
            self.key = self.bits[self.sifted[keep]]
            self.qber = qber
            if qber > self.qber_tol or self.key.size == 0:
                reason = (
                    f"QBER {qber:.3f} above the tolerance {self.qber_tol:g} fixed in advance: eavesdropper suspected"
                    if qber > self.qber_tol
                    else "no key bits left"
                )
                return self._abort(reason)
            # even error correction at the Shannon limit (n h(Q) bits, one way) would leave no key
            self.tag_bits = auth.verification_tag_bits(self.key.size, self.eps_cor)
            self.result["verification_tag_bits"] = self.tag_bits
            best = self._bound(
                self.key.size, int(math.ceil(self.key.size * finite_key.binary_entropy(qber))) + self.tag_bits
            )
            if best.length <= 0:
                return self._too_short(best)
            self.seed = int(self.rng.integers(2**62))
            # block sizes from the sample's QBER, at least one error in the sample's worth
            self.sizes = cascade.block_sizes(max(qber, 1.0 / self.sample.size), self.key.size, SCHEDULE)
            self._send("bb84.ec", {"qber": qber, "seed": self.seed, "sizes": self.sizes, "schedule": SCHEDULE})
            self.phase = "ec"
            return Step(progress={"phase": "error correction", "qber": round(qber, 6)})
        if msg.channel in ("bb84.ask", "bb84.ecdone") and self.phase == "ec" and self.key is None:
            return Step.fail(f"{msg.channel} from {self.peer} before the key was sifted")
        if msg.channel == "bb84.ask" and self.phase == "ec" and self.key is not None:
            rnd = int(body["round"])
            answers = self.answers.get(rnd)
            if answers is not None:  # a repeat: our answer was lost; nothing new is disclosed
                self._send("bb84.ans", {"parities": answers, "round": rnd}, record=False)
                return None
            self._heard(msg)
            asks = [(int(p), int(lo), int(hi)) for p, lo, hi in body["ranges"]]
            answers = cascade.alice_parities(self.key, self.seed, asks, len(self.sizes))
            self.leaked += len(answers)  # every parity disclosed is one bit leaked
            self.answers[rnd] = answers
            self._send("bb84.ans", {"parities": answers, "round": rnd})
            return None
        if msg.channel == "bb84.ecdone" and self.phase == "ec" and self.key is not None:
            self._heard(msg)
            self.result["leaked_bits"] = self.leaked
            self.result.update(
                error_correction=f"Cascade (Brassard, Salvail 1993), {SCHEDULE} block sizes {self.sizes}",
                ec_rounds=int(body.get("rounds", 0)),
            )
            bound = self._bound(self.key.size, cascade.leak_ec(self.leaked) + self.tag_bits)
            if bound.length <= 0:
                return self._too_short(bound)
            m = bound.length
            # verification: fresh hash keys drawn now, after Bob's key is fixed (auth)
            data = auth.bits_to_bytes(self.key)
            hash_keys = [int(r) for r in self.rng.integers(0, 2**64, size=self.tag_bits // 64, dtype=np.uint64)]
            tags = [auth.poly_hash(r, data, self.key.size) for r in hash_keys]
            seed_bits = self.rng.integers(2, size=self.key.size + m - 1)
            self.final = toeplitz_hash(self.key, seed_bits, m)
            self.key_id = f"{self.ctx.task_id}-{self.ctx.attempt}"
            pa = {
                "verify": {"keys": [f"{r:016x}" for r in hash_keys], "tags": [f"{t:016x}" for t in tags]},
                "seed": pack(seed_bits),
                "seed_len": int(seed_bits.size),
                "m": m,
                "key_id": self.key_id,
            }
            self.transcript.add(self.ctx.qubot_id, "bb84.pa", pa)  # Alice's tag covers all up to here
            pa["tag"] = f"{self.transcript.tag(self.r, self.pad_alice):016x}"
            self._send("bb84.pa", pa, record=False)
            self.phase = "pa"
            return None
        if msg.channel == "bb84.done" and self.phase == "pa":
            self._heard(msg)
            if str(body.get("tag")) != f"{self.transcript.tag(self.r, self.pad_bob):016x}":
                return self._failed(
                    f"authentication failed: {self.peer}'s tag does not match the transcript "
                    "(a message was altered or forged on the classical channel)"
                )
            if body.get("verified") is not True:
                return Step.fail(f"peer {self.peer} did not confirm the verification tags")
            keep_key(keystore(self.ctx.robot), self.peer, self.key_id, self.final)
            return Step.complete(self._final(aborted=False))
        if msg.channel == "bb84.abort":
            if body.get("missing"):  # the peer lost that segment (a restart): the next run uses another
                self.pool.drop(str(body["missing"]))
            elif isinstance(body.get("used"), dict):
                self.pool.skip(str(body["used"].get("segment")), int(body["used"].get("used", 0)))
            return self._failed(f"peer aborted: {body.get('reason')}")
        return None

    def _abort(self, reason: str) -> Step:
        self._send("bb84.abort", {"reason": reason})
        return self._failed(reason)

    def _failed(self, reason: str) -> Step:
        """A QKD without a key did not do its job: the task fails with the reason a person
        reads, and keeps what was measured (the QBER, the lengths) as its result."""
        return Step(done=True, result=self._final(aborted=True, reason=reason), error=f"{reason}, no key")

    def _bound(self, key_bits: int, leak_ec: int) -> finite_key.FiniteKey:
        """Eq. (2) for a block of `key_bits` (finite_key), recorded in the result with every term."""
        bound = finite_key.key_length(key_bits, self.sample.size, self.qber_tol, leak_ec, self.eps_sec, self.eps_cor)
        self.result["finite_key"] = bound.as_dict()
        return bound

    def _too_short(self, bound: finite_key.FiniteKey) -> Step:
        """Abort in one line naming the --bits that would have left a key at this QBER (the
        bound's terms are in the result's `finite_key`)."""
        need = finite_key.min_sifted_length(
            self.qber,
            self.eps_sec,
            self.eps_cor,
            SAMPLE_FRACTION,
            cascade.LEAK_EFFICIENCY,
            self.tag_bits,
            qber_tol=self.qber_tol,
        )
        reason = f"finite-key bound: {bound.n + bound.k} sifted bits at QBER {self.qber:.3f} leave no key"
        if need is None:
            reason += f" (no block does at tolerance {self.qber_tol:g}: lower --qber-tolerance)"
        else:
            sifted = max(1, int(self.result.get("sifted_length") or 1))
            # 20% above the estimate: the sifting's spread and Cascade's leak vary from run to run
            qubits = int(math.ceil(1.2 * need * self.n / sifted))
            self.result.update(min_sifted_length=need, min_bits=qubits)
            reason += f" (use --bits {qubits} or more)"
        return self._abort(reason)

    def _final(self, aborted: bool, reason: str | None = None) -> dict[str, Any]:
        res = dict(self.result)
        res.update(aborted=aborted, privacy_amplification="Toeplitz hashing", resent=self.resent)
        res.setdefault("qber", None)
        res["auth_bits_available"] = self.pool.available
        if aborted:
            res.update(final_length=0, key_length=0, reason=reason)
        else:
            res.update(
                final_length=int(self.final.size),
                key_length=int(self.final.size) - kept_bits(self.final.size),
                auth_bits_kept=kept_bits(self.final.size),
                key_id=self.key_id,
                keys_equal=True,  # Bob's tags matched: the keys differ with probability <= epsilon_cor
            )
        return QkdResult.model_validate(res).model_dump()

    def cancel(self) -> None:
        if self.refusal is None:
            self._send("bb84.abort", {"reason": "canceled"})
