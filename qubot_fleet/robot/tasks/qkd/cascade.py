"""Cascade error correction (Brassard and Salvail, EUROCRYPT '93), with its backtracking.

Bob, who corrects, drives; Alice only answers parities.  In pass i both permute the key
with a shared seed (pass 1 unpermuted) and cut it into blocks of k_i bits; for every block
whose parity differs from Alice's, BINARY (ask the parity of the first half, keep the
half whose parities differ, repeat) finds one error and Bob flips it.  Flipping a bit
changes the parity of the block that holds it in every earlier pass, so blocks that
agreed now differ: Cascade goes back and corrects those too (the "cascade"), smallest
blocks first, until no block of any pass so far differs, then starts the next pass.

What makes it thrifty: every parity Alice disclosed is remembered, with the parity of the
other half that follows from it, so a later search through a block it already bisected
asks nothing new; every parity asked is one bit leaked and counted.  Searches in disjoint
blocks of one pass run together, one round trip per level.

What Bob's requests tell Eve (`leak_ec`): every parity Alice sends, Bob compares once with
his own, and his next request shows the outcome (he searches a block only if the parities
differ, asks next in the half whose parities differ, backtracks into blocks a flip made
odd).  An outcome is the parity of the errors in that range: in general attacks the error
pattern is correlated with what Eve holds, so we count it as a leaked bit too, one per
parity Alice sent.  The derived parities (the other half, known from its parent) and the
flips that follow are functions of those outcomes and add nothing.  A tighter accounting
of two-way reconciliation could lower this; the bound here does not lean on one.

Block sizes, `block_sizes`: Brassard and Salvail's k_1 = 0.73 / Q and k_i = 2 k_(i-1),
four passes ("original", what the executors use: few round trips); or k_1 = 0.8 / Q,
k_2 = 5 / Q, then n / 2 for eight more passes ("yan": Yan et al. 2008, one of the
schedules compared by Martinez-Mateo, Pacher, Peev, Ciurana, Martin, "Demystifying the
information reconciliation protocol Cascade", QIC 15, 2015), which leaks less and talks
more.  The session's schedule is named in the result.  Pure: no messages, no clock; `reconcile` runs both sides in one
process for tests and experiments, `CascadeBob` and `alice_parities` serve the executors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "EFFICIENCY",
    "LEAK_EFFICIENCY",
    "SCHEDULES",
    "CascadeBob",
    "Reconciled",
    "alice_parities",
    "block_sizes",
    "leak_ec",
    "permutation",
    "reconcile",
]

SCHEDULES = ("original", "yan")
# leak / (n h(Q)) this implementation stays under at Q = 2-5% (tests/test_qkd_cascade.py,
# docs/comms.md); the finite-key advice on block sizes assumes it
EFFICIENCY = 1.2


def leak_ec(parities: int) -> int:
    """Bits error correction disclosed: Alice's parities and Bob's comparisons of them (module doc)."""
    return 2 * int(parities)


LEAK_EFFICIENCY = leak_ec(1) * EFFICIENCY  # leak_EC / (n h(Q)), both directions


def permutation(seed: int, pass_no: int, n: int) -> np.ndarray:
    """The shared shuffle of a pass (pass 0 keeps the order)."""
    if pass_no == 0:
        return np.arange(n)
    return np.random.default_rng([int(seed), int(pass_no)]).permutation(n)


def block_sizes(qber: float, n: int, schedule: str = "original") -> list[int]:
    """Block sizes of every pass for an estimated QBER (each within [2, n]).

    original: Brassard and Salvail 1993, k_1 = ceil(0.73 / Q), doubling, 4 passes.
    yan:      k_1 = ceil(0.8 / Q), k_2 = ceil(5 / Q), then n / 2 (Yan et al. 2008, as
              compared by Martinez-Mateo et al. 2015), 10 passes.
    """
    q = max(float(qber), 1e-6)

    def clamp(k: float) -> int:
        return int(max(2, min(n, math.ceil(k))))

    if schedule == "original":
        k1 = clamp(0.73 / q)
        return [clamp(k1 * 2**i) for i in range(4)]
    if schedule == "yan":
        return [clamp(0.8 / q), clamp(5 / q)] + [clamp(n / 2)] * 8
    raise ValueError(f"unknown Cascade schedule {schedule!r} (known: {', '.join(SCHEDULES)})")


def alice_parities(key: np.ndarray, seed: int, asks: list[tuple[int, int, int]], passes: int) -> list[int]:
    """Alice's parities of the asked ranges (pass, lo, hi) of her permuted key."""
    n = key.size
    prefix: dict[int, np.ndarray] = {}
    out = []
    for p, lo, hi in asks:
        if not (0 <= p < passes and 0 <= lo < hi <= n):
            raise ValueError(f"range {[p, lo, hi]} is outside {passes} passes of {n} bits")
        if p not in prefix:
            x = np.concatenate(([0], np.bitwise_xor.accumulate(key[permutation(seed, p, n)].astype(np.int8))))
            prefix[p] = x
        out.append(int(prefix[p][hi] ^ prefix[p][lo]))
    return out


@dataclass
class _Pass:
    k: int
    perm: np.ndarray
    inverse: np.ndarray
    alice: np.ndarray  # Alice's block parities
    bob: np.ndarray  # Bob's block parities, kept up to date as he flips bits

    def block(self, b: int) -> tuple[int, int]:
        return b * self.k, min((b + 1) * self.k, self.perm.size)


@dataclass
class CascadeBob:
    """Bob's side as a state machine: `asks` to send, `receive` Alice's answers, until `done`."""

    key: np.ndarray  # corrected in place
    seed: int
    sizes: list[int]
    leaked: int = 0
    rounds: int = 0
    flips: int = 0
    backtracks: int = 0  # searches in blocks of an earlier pass, set off by a later flip
    done: bool = False
    asks: list[tuple[int, int, int]] = field(default_factory=list)
    passes: list[_Pass] = field(default_factory=list)
    known: dict[tuple[int, int, int], int] = field(default_factory=dict)
    searches: list[list[int]] = field(default_factory=list)  # [pass, lo, hi] with odd difference
    asking_blocks: bool = False  # the asks are the block parities of the newest pass

    def __post_init__(self) -> None:
        self.key = np.asarray(self.key, dtype=np.int8)
        if not self.sizes or any(k < 1 for k in self.sizes):
            raise ValueError(f"bad block sizes {self.sizes}")
        self._advance()

    def _bob(self, p: int, lo: int, hi: int) -> int:
        return int(np.bitwise_xor.reduce(self.key[self.passes[p].perm[lo:hi]])) if hi > lo else 0

    def _start_pass(self) -> None:
        p, n = len(self.passes), self.key.size
        k = min(self.sizes[p], n)
        perm = permutation(self.seed, p, n)
        inverse = np.empty(n, dtype=np.int64)
        inverse[perm] = np.arange(n)
        starts = np.arange(0, n, k)
        bob = np.bitwise_xor.reduceat(self.key[perm], starts).astype(np.int8)
        self.passes.append(_Pass(k, perm, inverse, np.zeros(starts.size, dtype=np.int8), bob))
        self.asks = [(p, int(lo), min(int(lo) + k, n)) for lo in starts]
        self.asking_blocks = True

    def _flip(self, x: int) -> None:
        self.key[x] ^= 1
        self.flips += 1
        if self.flips > self.key.size:  # every honest flip removes an error: at most n of them
            raise ValueError("Cascade does not converge: Alice's parities disagree with any key")
        for ps in self.passes:
            ps.bob[ps.inverse[x] // ps.k] ^= 1

    def receive(self, parities: list[int]) -> None:
        if self.done or len(parities) != len(self.asks):
            raise ValueError(f"{len(parities)} parities for {len(self.asks)} ranges asked")
        self.leaked += len(parities)
        self.rounds += 1
        for (p, lo, hi), a in zip(self.asks, parities):
            self.known[(p, lo, hi)] = int(a) & 1
        if self.asking_blocks:
            self.passes[-1].alice[:] = [int(a) & 1 for a in parities]
            self.asking_blocks = False
        self.asks = []
        self._advance()

    def _advance(self) -> None:
        """Work locally (known parities, flips) until Alice must be asked, or all is done."""
        while not self.asks:
            if self.searches:
                self._step_searches()
                continue
            odd = [(p, np.flatnonzero(ps.alice != ps.bob)) for p, ps in enumerate(self.passes)]
            odd = [(p, blocks) for p, blocks in odd if blocks.size]
            if odd:  # the smallest blocks first: the cheapest searches
                p, blocks = min(odd, key=lambda item: self.passes[item[0]].k)
                self.searches = [[p, *self.passes[p].block(int(b))] for b in blocks]
                if p < len(self.passes) - 1:
                    self.backtracks += len(self.searches)
                continue
            if len(self.passes) < len(self.sizes):
                self._start_pass()
                continue
            self.done = True
            return

    def _step_searches(self) -> None:
        """Descend every search as far as known parities go; ask for the next unknown ones."""
        still = []
        for search in self.searches:
            p, lo, hi = search
            while True:
                if hi - lo == 1:
                    self._flip(int(self.passes[p].perm[lo]))
                    break
                mid = (lo + hi) // 2
                a_left = self.known.get((p, lo, mid))
                if a_left is None:
                    self.asks.append((p, lo, mid))
                    still.append([p, lo, hi])
                    break
                # Alice's parity of the current range is known (a block, or a half below);
                # the other half's follows from it
                self.known.setdefault((p, mid, hi), self.known[(p, lo, hi)] ^ a_left)
                if a_left != self._bob(p, lo, mid):
                    hi = mid
                else:
                    lo = mid
        self.searches = still


@dataclass(frozen=True)
class Reconciled:
    key: np.ndarray
    leaked: int
    rounds: int
    errors_before: int
    errors_left: int

    def efficiency(self) -> float:
        """leak / (n h(e)), e the error fraction before correction (inf if there were none)."""
        n = self.key.size
        e = self.errors_before / n if n else 0.0
        h = -e * math.log2(e) - (1 - e) * math.log2(1 - e) if 0 < e < 1 else 0.0
        return self.leaked / (n * h) if h > 0 else math.inf


def reconcile(alice: np.ndarray, bob: np.ndarray, seed: int, sizes: list[int]) -> Reconciled:
    """Both sides in one process, through the same code the executors use."""
    alice = np.asarray(alice, dtype=np.int8)
    corrector = CascadeBob(np.asarray(bob, dtype=np.int8).copy(), seed, sizes)
    before = int(np.count_nonzero(alice != np.asarray(bob, dtype=np.int8)))
    while not corrector.done:
        corrector.receive(alice_parities(alice, seed, corrector.asks, len(sizes)))
    left = int(np.count_nonzero(alice != corrector.key))
    return Reconciled(corrector.key, corrector.leaked, corrector.rounds, before, left)
