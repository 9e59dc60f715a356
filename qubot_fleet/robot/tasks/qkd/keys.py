"""Classical side of QKD and of authenticated messages: pure functions and a key store.

Why separate from the protocol state machines: every step here is deterministic given
its inputs, so both ends (and the tests) compute the same thing from the same public
messages.

- Sifting and QBER: keep positions where both bases match (and the qubit arrived);
  a random sample of them is disclosed to estimate the QBER, then discarded.
- Error correction: Cascade with backtracking (`cascade`); every parity disclosed is
  counted as leaked.  Verification tags (`auth`: a polynomial hash over GF(2^64) under
  fresh keys, eps_cor-correct) catch the rare leftover error (then the key is
  discarded); their bits are counted as leaked too.
- Privacy amplification: a Toeplitz matrix over GF(2) (a 2-universal hash family)
  with a public random seed compresses the corrected key to the length the finite-key
  bound allows (`finite_key`: Tomamichel, Lim, Gisin, Renner 2012).
- Authentication: HMAC-SHA256 under a final key, over the canonical JSON of the
  message's sender, receiver, channel, session, seq and body.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from qubot_fleet.robot.tasks.qkd.finite_key import sample_size

if TYPE_CHECKING:  # bob.py builds on this module; only the annotation names its type
    from qubot_fleet.robot.tasks.qkd.bob import BobShared

log = logging.getLogger("qubot_fleet.comms")

__all__ = [
    "AUTH_BITS",
    "AuthPool",
    "KeyStore",
    "QkdState",
    "Segment",
    "as_bits",
    "keep_key",
    "kept_bits",
    "keystore",
    "mac_of",
    "pack",
    "qkd_state",
    "sample_indices",
    "sifted_positions",
    "toeplitz_hash",
    "unpack",
    "verify_mac",
]


def toeplitz_hash(key: np.ndarray, seed_bits: np.ndarray, m: int) -> np.ndarray:
    """T k mod 2 for the m x n Toeplitz matrix T[i, j] = seed_bits[i - j + n - 1].

    Computed as one convolution (FFT), so a 10^6-bit key hashes in well under a second.
    """
    n = len(key)
    if m <= 0 or n == 0:
        return np.zeros(0, dtype=np.int64)
    if len(seed_bits) != n + m - 1:
        raise ValueError(f"Toeplitz seed must have n + m - 1 = {n + m - 1} bits, got {len(seed_bits)}")
    size = 1 << int(math.ceil(math.log2(2 * n + m)))
    conv = np.fft.irfft(np.fft.rfft(seed_bits.astype(float), size) * np.fft.rfft(key.astype(float), size), size)
    # row i of T k = sum_j seed[i - j + n - 1] key[j] = conv[i + n - 1]
    return (np.rint(conv[n - 1 : n - 1 + m]).astype(np.int64)) & 1


def bits_to_hex(bits: np.ndarray) -> str:
    return np.packbits(bits.astype(np.uint8)).tobytes().hex()


# -- keys in use -------------------------------------------------------------------


AUTH_BITS = 192  # one BB84 session's Wegman-Carter material: hash key r, Alice's pad, Bob's pad


@dataclass
class Segment:
    """Secret bits shared with one peer for authentication, used from the front, never twice."""

    segment_id: str  # "psk" for the deployment's pre-shared secret, else the key id it was kept from
    bits: np.ndarray
    used: int = 0


@dataclass
class AuthPool:
    """The Wegman-Carter material shared with one peer: segments in the order they arrived.

    Why segments named by id and not one stream: the two sides can disagree on the newest
    segment (Bob keeps a key Alice never confirmed, a restart loses the QKD segments but not
    the pre-shared one), so a session names the segment and offset it uses and the other
    side checks it holds that segment and has not used those bits.
    """

    segments: list[Segment] = field(default_factory=list)

    def add(self, segment_id: str, bits: np.ndarray) -> None:
        if any(s.segment_id == segment_id for s in self.segments):
            return  # the same pre-shared secret again, or a repeat of a kept key
        self.segments.append(Segment(segment_id, np.asarray(bits, dtype=np.uint8) & 1))

    @property
    def available(self) -> int:
        return sum(s.bits.size - s.used for s in self.segments)

    def take(self, n: int) -> tuple[str, int, np.ndarray] | None:
        """The newest segment with n unused bits: (its id, offset, the bits), marked used."""
        for s in reversed(self.segments):
            if s.bits.size - s.used >= n:
                offset, s.used = s.used, s.used + n
                return s.segment_id, offset, s.bits[offset : offset + n]
        return None

    def reserve(self, segment_id: str, offset: int, n: int) -> np.ndarray:
        """The bits a peer proposes (segment, offset), marked used; ValueError if missing or used."""
        for s in self.segments:
            if s.segment_id == segment_id:
                if offset < s.used:
                    raise ValueError(f"authentication bits {segment_id}[{offset}] already used (up to {s.used})")
                if offset + n > s.bits.size:
                    raise ValueError(f"authentication segment {segment_id} has {s.bits.size} bits, not {offset + n}")
                s.used = offset + n
                return s.bits[offset : offset + n]
        raise ValueError(f"no authentication segment {segment_id}")

    def drop(self, segment_id: str) -> None:
        self.segments = [s for s in self.segments if s.segment_id != segment_id]

    def skip(self, segment_id: str, used: int) -> None:
        """Never use bits of a segment below `used` (the peer has used them)."""
        for s in self.segments:
            if s.segment_id == segment_id:
                s.used = min(max(s.used, int(used)), s.bits.size)


@dataclass
class KeyStore:
    """The communication QCU's keys: peer -> (key id, key bytes), the authentication
    material shared with each peer, and what was rejected."""

    keys: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    lengths: dict[str, int] = field(default_factory=dict)  # bits of each key (its bytes are padded)
    auth: dict[str, AuthPool] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    accepted: int = 0
    version: int = 0  # counts changes, so a node can see cheaply that the keys changed

    def pool(self, peer: str) -> AuthPool:
        return self.auth.setdefault(peer, AuthPool())

    def preshare(self, peer: str, secret: bytes) -> None:
        """The deployment's pre-shared secret with `peer` (nodes.qkd_files reads it)."""
        self.pool(peer).add("psk", np.unpackbits(np.frombuffer(secret, dtype=np.uint8)))
        self.version += 1

    def put(self, peer: str, key_id: str, key: bytes, bits: int | None = None) -> None:
        self.keys[peer] = (key_id, key)
        self.lengths[peer] = 8 * len(key) if bits is None else int(bits)
        self.version += 1

    def get(self, peer: str) -> tuple[str, bytes] | None:
        return self.keys.get(peer)

    def forget(self, peer: str) -> None:
        self.keys.pop(peer, None)
        self.lengths.pop(peer, None)
        self.version += 1

    def reject(self, reason: str, sender: str, channel: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        log.warning(
            "rejected %s message from %s on %s (total rejected %d)",
            reason,
            sender,
            channel,
            sum(self.rejected.values()),
        )


def kept_bits(final_length: int) -> int:
    """How many bits of a new key are kept to authenticate the next session (the rest is the key)."""
    return min(int(final_length), AUTH_BITS)


def keep_key(store: KeyStore, peer: str, key_id: str, final: np.ndarray) -> None:
    """Store a new key: its first kept_bits for the next session's tags, the rest for use."""
    kept = kept_bits(final.size)
    store.pool(peer).add(key_id, final[:kept])
    if final.size > kept:
        store.put(peer, key_id, np.packbits(final[kept:].astype(np.uint8)).tobytes(), int(final.size - kept))
    store.version += 1


@dataclass
class QkdState:
    """What QKD keeps per qubot between its tasks, in the communication QCU: the key store
    (per peer: keys and the authentication pool) and Bob's sessions (``bob.BobShared``,
    made when the first BB84 message arrives)."""

    keys: KeyStore = field(default_factory=lambda: KeyStore())
    bob: BobShared | None = None


def qkd_state(robot: Any) -> QkdState:
    """The robot's QkdState, held by its communication QCU (made on first use)."""
    comm = robot.mqcu.communication
    if not isinstance(comm.held, QkdState):
        comm.held = QkdState()
    return comm.held


def keystore(robot: Any) -> KeyStore:
    """The key store kept in the robot's communication QCU (made on first use)."""
    return qkd_state(robot).keys


def _canonical(sender: str, receiver: str, channel: str, session: str, body: dict[str, Any]) -> bytes:
    return json.dumps([sender, receiver, channel, session, body], sort_keys=True, separators=(",", ":")).encode()


def mac_of(key: bytes, sender: str, receiver: str, channel: str, session: str, body: dict[str, Any]) -> str:
    return hmac.new(key, _canonical(sender, receiver, channel, session, body), hashlib.sha256).hexdigest()


def verify_mac(
    store: KeyStore, me: str, sender: str, channel: str, session: str, body: dict[str, Any], mac: str | None
) -> bool:
    """True when `mac` is the HMAC under the key shared with `sender`; else counted and logged.

    The MAC covers addresses, channel, session and body, not the wire `seq` (the node
    numbers messages after the executor wrote them); a protocol that must refuse
    replays puts its own counter in the body.
    """
    entry = store.get(sender)
    if entry is None:
        store.reject("no-key", sender, channel)
        return False
    if not mac:
        store.reject("unauthenticated", sender, channel)
        return False
    want = mac_of(entry[1], sender, me, channel, session, body)
    if not hmac.compare_digest(want, str(mac)):
        store.reject("bad-mac", sender, channel)
        return False
    store.accepted += 1
    return True


def sample_indices(rng: np.random.Generator, n: int, fraction: float) -> np.ndarray:
    k = sample_size(n, fraction)
    return np.sort(rng.choice(n, size=k, replace=False)) if k else np.zeros(0, dtype=np.int64)


def as_bits(values: Sequence[int]) -> np.ndarray:
    return np.asarray(values, dtype=np.int64) & 1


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
