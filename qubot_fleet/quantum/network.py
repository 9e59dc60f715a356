"""The simulated quantum physical layer: a noisy quantum channel and an entanglement source.

Why one pure module: every quantum state that crosses between qubots lives here and
nowhere else, so the simulation is honest in one place and testable without a network.
`nodes/qnet.py` is the thin zenoh shell around it (pub/sub relay plus a queryable).

Two services:

* Quantum channel (`transmit`): single qubits given as prepared states travel from a
  sender to a receiver.  Each qubit is lost with probability `loss`, depolarized with
  probability `depolarize` (the unravelled channel of `quantum.density`), and, on the
  one link named by `eavesdrop`, intercepted and resent by Eve in a random Z/X basis
  (`quantum.protocols.bb84_intercept_resend`, applied to a batch at once).
* Entanglement source and qubit store: `pair` makes Bell pairs |Phi+> (a Werner state
  when `depolarize` > 0, so S = 2 sqrt 2 (1 - p) and teleportation fidelity 1 - p/2),
  and hands each holder opaque handles.  The joint density matrix stays here; a holder
  may only act on its own handles (local gates, measurements), may `send` a qubit to a
  peer over the noisy channel, and may ask for the `fidelity` of one of its qubits with
  a state that was `prepare`d earlier (qnet knows the state that was sent; the holder
  learns only the number).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qubot_fleet.quantum import gates as g
from qubot_fleet.quantum.channel import (
    _BB84,
    QubitError,
    amps_from_pairs,
    amps_to_pairs,
    bb84_states,
    depolarize_batch,
    measure_bb84,
)
from qubot_fleet.quantum.density import DensityMatrix
from qubot_fleet.quantum.held import (
    DEFAULT_QUOTA,
    LOCAL_GATES,
    MAX_SYSTEM_QUBITS,
    ONE_QUBIT,
    ROTATIONS,
    TWO_QUBIT,
    Counters,
    HeldQubit,
    HeldSystem,
    QnetError,
)
from qubot_fleet.quantum.protocols import bell_pair
from qubot_fleet.quantum.state import fidelity

__all__ = [
    "LOCAL_GATES",
    "MAX_SYSTEM_QUBITS",
    "QnetError",
    "QuantumNetwork",
    "amps_from_pairs",
    "amps_to_pairs",
    "bb84_states",
    "depolarize_batch",
    "measure_bb84",
]


@dataclass
class QuantumNetwork:
    """All quantum state of the fleet; one instance per qnet process (not thread-safe)."""

    rng: np.random.Generator
    loss: float = 0.0
    depolarize: float = 0.0
    eavesdrop: tuple[str, str] | None = None
    quota: int = DEFAULT_QUOTA
    counters: Counters = field(default_factory=Counters)
    _qubits: dict[str, HeldQubit] = field(default_factory=dict)
    _systems: dict[int, HeldSystem] = field(default_factory=dict)
    _references: dict[str, np.ndarray] = field(default_factory=dict)
    _ids: Any = field(default_factory=itertools.count)

    def __post_init__(self) -> None:
        for name in ("loss", "depolarize"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {v}")
        if self.eavesdrop is not None and (len(self.eavesdrop) != 2 or self.eavesdrop[0] == self.eavesdrop[1]):
            raise ValueError(f"eavesdrop must name two different qubots, got {self.eavesdrop!r}")

    # -- quantum channel -----------------------------------------------------------
    def eve_on(self, a: str, b: str) -> bool:
        """Eve sits on the link between the two named qubots (both directions)."""
        return self.eavesdrop is not None and {a, b} == set(self.eavesdrop)

    def transmit(
        self, sender: str, receiver: str, qubits: Sequence[Sequence[Sequence[float]]]
    ) -> list[list[list[float]] | None]:
        """Carry prepared single qubits over the link; None marks a lost qubit."""
        n = len(qubits)
        if n == 0:
            return []
        try:
            amps = np.stack([amps_from_pairs(q) for q in qubits])
        except QubitError as exc:
            raise QnetError("bad-state", str(exc)) from None
        self.counters.transmitted += n
        lost = self.rng.random(n) < self.loss if self.loss else np.zeros(n, dtype=bool)
        self.counters.lost += int(lost.sum())
        if self.eve_on(sender, receiver):
            # intercept-resend (protocols.bb84_intercept_resend, batched): Eve measures in a
            # random basis and sends the eigenstate she saw
            bases = self.rng.integers(2, size=n)
            amps = _BB84[measure_bb84(amps, bases, self.rng), bases]
            self.counters.intercepted += n
        if self.depolarize:
            amps, hit = depolarize_batch(amps, self.depolarize, self.rng)
            self.counters.depolarized += hit
        return [None if lost[i] else amps_to_pairs(amps[i]) for i in range(n)]

    # -- entanglement source and qubit store ----------------------------------------
    def live(self, holder: str | None = None) -> int:
        return sum(1 for q in self._qubits.values() if holder is None or q.owner == holder)

    def _new_system(self, rho: DensityMatrix, owners: Sequence[str]) -> list[str]:
        sid = next(self._ids)
        handles = [f"h{sid}.{i}" for i in range(len(owners))]
        self._systems[sid] = HeldSystem(rho, handles)
        for h, o in zip(handles, owners):
            self._qubits[h] = HeldQubit(o, sid)
        return handles

    def _check_quota(self, holder: str, extra: int) -> None:
        if self.live(holder) + extra > self.quota:
            raise QnetError("quota", f"{holder} would hold more than {self.quota} live qubits; release some")

    def pair(self, holder: str, peer: str, count: int = 1) -> tuple[list[str], list[str]]:
        """`count` Bell pairs: the first half of each to `holder`, the second to `peer`."""
        if holder == peer:
            raise QnetError("bad-peer", "a pair needs two different holders")
        if not 1 <= int(count) <= self.quota:
            raise QnetError("bad-count", f"count must be in [1, {self.quota}], got {count}")
        self._check_quota(holder, count)
        self._check_quota(peer, count)
        mine, theirs = [], []
        for _ in range(int(count)):
            a, b = self._new_system(bell_pair(self.depolarize), [holder, peer])
            mine.append(a)
            theirs.append(b)
        self.counters.pairs += int(count)
        return mine, theirs

    def prepare(self, holder: str, state: Sequence[Sequence[float]]) -> str:
        """A fresh qubit in `state`, remembered as the reference for later `fidelity`."""
        self._check_quota(holder, 1)
        try:
            amps = amps_from_pairs(state)
        except QubitError as exc:
            raise QnetError("bad-state", str(exc)) from None
        (h,) = self._new_system(DensityMatrix.from_state(amps), [holder])
        self._references[h] = amps
        return h

    def _own(self, holder: str, handle: str) -> HeldQubit:
        q = self._qubits.get(handle)
        if q is None:
            raise QnetError("unknown-handle", f"no live qubit {handle!r}")
        if q.owner != holder:
            raise QnetError("not-holder", f"{holder} does not hold {handle!r}")
        return q

    def _join(self, handles: Sequence[str]) -> tuple[HeldSystem, list[int]]:
        """One system holding all `handles` (tensoring separate systems), and their indices."""
        sids = list(dict.fromkeys(self._qubits[h].system for h in handles))
        if len(sids) > 1:
            n = sum(self._systems[s].rho.n_qubits for s in sids)
            if n > MAX_SYSTEM_QUBITS:
                raise QnetError("too-large", f"joint system of {n} qubits exceeds {MAX_SYSTEM_QUBITS}")
            rho, names = None, []
            for s in sids:  # later systems become the higher qubits
                sys_ = self._systems.pop(s)
                rho = sys_.rho.matrix if rho is None else np.kron(sys_.rho.matrix, rho)
                names += sys_.handles
            sid = sids[0]
            self._systems[sid] = HeldSystem(DensityMatrix(n, rho), names)
            for h in names:
                self._qubits[h].system = sid
        system = self._systems[self._qubits[handles[0]].system]
        return system, [system.handles.index(h) for h in handles]

    def gate(self, holder: str, name: str, handles: Sequence[str], params: Sequence[float] = ()) -> None:
        """A local gate: every qubit it touches must be the caller's."""
        name = str(name).lower()
        if name in ONE_QUBIT:
            gate = ONE_QUBIT[name]
        elif name in ROTATIONS:
            if len(params) != 1:
                raise QnetError("bad-gate", f"{name} takes one angle, got {list(params)}")
            try:
                gate = ROTATIONS[name](float(params[0]))
            except ValueError as exc:
                raise QnetError("bad-gate", str(exc)) from None
        elif name in TWO_QUBIT:
            gate = TWO_QUBIT[name]
        else:
            raise QnetError("bad-gate", f"unknown gate {name!r} (local gates: {', '.join(LOCAL_GATES)})")
        if len(handles) != gate.n_qubits or len(set(handles)) != len(handles):
            raise QnetError("bad-gate", f"{name} acts on {gate.n_qubits} distinct qubits, got {list(handles)}")
        for h in handles:
            self._own(holder, h)
        system, idx = self._join(handles)
        system.rho.apply(gate, *idx)
        self.counters.gates += 1

    def measure(self, holder: str, handle: str, angle: float = 0.0) -> int:
        """Measure one own qubit along cos(angle) Z + sin(angle) X; the qubit is consumed.

        angle 0 is the Z basis, pi/2 the X basis (bit 0 = |+>).  Rotating by RY(-angle)
        and reading Z is the CHSH convention of `quantum.protocols`.
        """
        self._own(holder, handle)
        if not math.isfinite(angle):
            raise QnetError("bad-angle", f"angle must be finite, got {angle}")
        system, (i,) = self._join([handle])
        if angle:
            system.rho.apply(g.RY(-angle), i)
        (bit,) = system.rho.measure([i], self.rng)
        self._drop(handle)
        self.counters.measured += 1
        return int(bit)

    def measure_y(self, holder: str, handle: str) -> int:
        """Measure in the Y basis (bit 0 = |+i>)."""
        self._own(holder, handle)
        system, (i,) = self._join([handle])
        system.rho.apply(g.SDG, i).apply(g.H, i)
        (bit,) = system.rho.measure([i], self.rng)
        self._drop(handle)
        self.counters.measured += 1
        return int(bit)

    def send(self, holder: str, handle: str, receiver: str) -> bool:
        """Hand one own qubit to `receiver` over the noisy channel; False if it was lost."""
        q = self._own(holder, handle)
        self._check_quota(receiver, 1)
        self.counters.transmitted += 1
        if self.loss and self.rng.random() < self.loss:
            self.counters.lost += 1
            self._drop(handle)
            return False
        system, (i,) = self._join([handle])
        if self.eve_on(holder, receiver):  # intercept-resend: Eve measures and re-prepares
            basis = int(self.rng.integers(2))
            if basis:
                system.rho.apply(g.H, i)
            system.rho.measure([i], self.rng)
            if basis:
                system.rho.apply(g.H, i)
            self.counters.intercepted += 1
        if self.depolarize:
            system.rho.depolarize(self.depolarize, [i])
            self.counters.depolarized += 1
        q.owner = receiver
        return True

    def fidelity(self, holder: str, handle: str, reference: str) -> float:
        """Fidelity of an own qubit with the state a `prepare` made (qnet's knowledge)."""
        self._own(holder, handle)
        ref = self._references.get(reference)
        if ref is None:
            raise QnetError("unknown-reference", f"no prepared state {reference!r}")
        system, (i,) = self._join([handle])
        rho = system.rho.reduced([i])
        return float(min(1.0, max(0.0, fidelity(ref, rho))))

    def release(self, holder: str, handles: Sequence[str]) -> int:
        """Discard own qubits (traced out); returns how many were released."""
        for h in handles:
            self._own(holder, h)
        for h in handles:
            self._drop(h)
        return len(handles)

    def forget_reference(self, reference: str) -> None:
        self._references.pop(reference, None)

    def _drop(self, handle: str) -> None:
        """Trace one qubit out of its system (after a measurement it is a product factor)."""
        q = self._qubits.pop(handle)
        system = self._systems[q.system]
        i = system.handles.index(handle)
        n = system.rho.n_qubits
        if n == 1:
            del self._systems[q.system]
            return
        keep = [k for k in range(n) if k != i]
        # reduced() is big-endian over its list; reversing keeps qubit keep[0] lowest.
        rho = system.rho.reduced(list(reversed(keep)))
        system.rho = DensityMatrix(n - 1, (rho + rho.conj().T) / 2)
        system.handles = [system.handles[k] for k in keep]

    # -- requests --------------------------------------------------------------------
    def run_ops(self, holder: str, ops: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        """Apply a batch of ops for `holder` in order; the first refused op stops the batch.

        Each op is a dict as `contract.qnet.QnetOp` dumps it; results are dicts for
        `contract.qnet.QnetOpResult`.  On a refusal the ops before it stay applied (a real
        lab cannot un-measure) and QnetError names the op's index.
        """
        results = []
        for n, op in enumerate(ops):
            try:
                results.append(self._run_op(holder, op))
            except QnetError as exc:
                self.counters.refused += 1
                raise QnetError(exc.reason, f"op {n} ({op.get('op')}): {exc.detail}") from None
        return results

    def _run_op(self, holder: str, op: dict[str, Any]) -> dict[str, Any]:
        kind = op.get("op")
        handles = list(op.get("handles") or [])
        if kind == "pair":
            peer = op.get("peer")
            if not peer:
                raise QnetError("bad-op", "pair needs a peer")
            mine, theirs = self.pair(holder, peer, int(op.get("count") or 1))
            return {"handles": mine, "peer_handles": theirs}
        if kind == "prepare":
            if op.get("state") is None:
                raise QnetError("bad-op", "prepare needs a state")
            return {"handles": [self.prepare(holder, op["state"])]}
        if kind == "gate":
            self.gate(holder, op.get("gate") or "", handles, op.get("params") or [])
            return {}
        if kind == "measure":
            return {"bits": self._measure_many(holder, handles, op)}
        if kind == "send":
            peer = op.get("peer")
            if not peer:
                raise QnetError("bad-op", "send needs a peer")
            lost = [not self.send(holder, h, peer) for h in handles]
            return {"handles": handles, "lost": lost}
        if kind == "fidelity":
            ref = op.get("reference")
            if not ref or len(handles) != 1:
                raise QnetError("bad-op", "fidelity needs one handle and a reference")
            return {"fidelity": self.fidelity(holder, handles[0], ref)}
        if kind == "release":
            self.release(holder, handles)
            return {}
        raise QnetError("bad-op", f"unknown op {kind!r}")

    def _measure_many(self, holder: str, handles: list[str], op: dict[str, Any]) -> list[int]:
        bases, angles = op.get("bases"), op.get("angles")
        n = len(handles)

        def spread(values: list[Any] | None, what: str) -> list[Any] | None:
            if values is None:
                return None
            if len(values) == 1:
                return list(values) * n
            if len(values) != n:
                raise QnetError("bad-op", f"{what}: one per handle or one for all, got {len(values)} for {n}")
            return list(values)

        bases, angles = spread(bases, "bases"), spread(angles, "angles")
        bits = []
        for k, h in enumerate(handles):
            basis = (bases[k] if bases else "z").lower()
            if basis == "y":
                bits.append(self.measure_y(holder, h))
                continue
            if basis not in ("z", "x"):
                raise QnetError("bad-op", f"basis must be z, x or y, got {basis!r}")
            angle = float(angles[k]) if angles else (math.pi / 2 if basis == "x" else 0.0)
            bits.append(self.measure(holder, h, angle))
        return bits
