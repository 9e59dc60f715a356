"""The sensing QCU: a probe qubit read by quantum non-demolition (QND) measurement.

Why QND: the paper notes that "quantum measurement destroys the quantum state" and
names QND measurement as a task of the information acquisition units (Section 2).
The sensing QCU holds a probe qubit (0) and a readout ancilla (1).  A QND readout of
the probe's Z couples it to a fresh ancilla with a CNOT and measures only the ancilla
(the scheme of repeated single-shot readout of a spin through an ancilla: Neumann et
al., Science 329, 542 (2010); of a flux qubit: Lupascu et al., Nature Phys. 3, 119
(2007)).  The first readout projects the probe onto a Z eigenstate, with the Born
probabilities of whatever state it was in (its X and Y are lost: that is the
back-action on the conjugate observables); later readouts repeat it, except where
the model says they do not:

    readout_error  the ancilla's outcome is misassigned with probability eps;
    flip           the readout itself flips the probe with probability q (a readout
                   that is not perfectly QND: the coupling does not quite commute
                   with the probe's Hamiltonian, or relaxation during readout).

so two successive readouts agree with probability

    (1 - q)(1 - 2 eps (1 - eps)) + q 2 eps (1 - eps),

whatever the probe's state was (``QndModel.agreement``).  Repeating the readout and
taking the majority beats the readout error; that is what QND is for.

What the probe holds: ``sense(theta)`` leaves it in RY(theta)|0>, the state a Rabi or
Ramsey sensing sequence leaves (P(1) = sin^2(theta/2)); ``flux_qubit_angle`` gives the
theta of a flux qubit's ground state at a flux bias (Mooij et al., Science 285, 1036
(1999)), the SQUID's own quantum two-level system.  The survey, whose sensors are read
classically (an FLL voltage, a Hall voltage), encodes each verdict in the probe
(``encode``) and keeps it there: the verdict leaves the sensing QCU as a copy, the
ancilla after one more CNOT (``copy_to_ancilla``), which the bus teleports on, so the
probe can be read again later and gives the same bit.

What a readout that is not QND does (``demolition_readout``): it measures the probe
itself and leaves it in |0> (the excitation is absorbed, as a photon counter absorbs the
photon it counts), so a verdict 1 is gone and a repeated readout disagrees.  Only a
readout of an observable that commutes with the probe's Z is QND for a Z verdict: one
in the X basis (``x_readout``) leaves it in |+> or |->, and the next Z readout is a coin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qubot_fleet.quantum.gates import CNOT, RY, H, X
from qubot_fleet.robot.qcu import QCU

__all__ = ["ANCILLA", "PROBE", "QndModel", "SensingQCU", "flux_qubit_angle"]

PROBE, ANCILLA = 0, 1
# h, for the flux qubit's energies (exact in the 2019 SI)
PLANCK = 6.62607015e-34  # J s
PHI0 = 2.067833848e-15  # Wb


@dataclass(frozen=True)
class QndModel:
    """Readout imperfections; both assumed, of the order single-shot qubit readouts reach."""

    readout_error: float = 0.01  # assumed: 99% assignment fidelity
    flip: float = 0.005  # assumed: 0.5% of readouts flip the probe (not perfectly QND)

    def __post_init__(self) -> None:
        for name in ("readout_error", "flip"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v < 0.5):
                raise ValueError(f"{name} must be a probability in [0, 0.5), got {v!r}")

    @property
    def agreement(self) -> float:
        """P(two successive readouts give the same bit)."""
        mis = 2.0 * self.readout_error * (1.0 - self.readout_error)
        return (1.0 - self.flip) * (1.0 - mis) + self.flip * mis

    def first_one(self, p1: float) -> float:
        """P(the first readout says 1) for a probe with Born probability p1 of |1>."""
        return p1 * (1.0 - self.readout_error) + (1.0 - p1) * self.readout_error


def flux_qubit_angle(bias_phi0: float, gap_hz: float = 5e9, persistent_current_a: float = 300e-9) -> float:
    """RY angle of a flux qubit's ground state at flux bias Phi_x - Phi0/2 = ``bias_phi0`` Phi0.

    H = -(eps sigma_z + Delta sigma_x) / 2 with eps = 2 I_p Phi0 bias and Delta = h gap:
    the ground state is cos(t/2)|0> + sin(t/2)|1> with t = atan2(Delta, eps), so it
    goes from |0> (one circulating current) to |1> (the other) across a flux step of
    width ~ Delta / (2 I_p), 2.7e-3 Phi0 at the defaults (typical: a few GHz, a few
    hundred nA; Mooij et al. 1999).
    """
    eps = 2.0 * persistent_current_a * PHI0 * float(bias_phi0)
    return math.atan2(PLANCK * gap_hz, eps)


class SensingQCU(QCU):
    """Two qubits: the probe (0) and the readout ancilla (1)."""

    def __init__(self, rng: np.random.Generator, name: str = "sensing", model: QndModel | None = None) -> None:
        super().__init__(name=name, role="sensing", n_qubits=2, rng=rng)
        self.model = model if model is not None else QndModel()
        self.readouts = 0
        self.demolitions = 0  # readouts that flipped the probe (the simulator's truth)
        self.disagreements = 0  # successive readouts of one preparation that differed
        self.pairs = 0  # successive readouts of one preparation
        self._last: int | None = None

    def sense(self, theta: float) -> None:
        """Probe := RY(theta)|0>, ancilla := |0>: the state a sensing sequence leaves."""
        self.reset()
        self.register.apply(RY(float(theta)), PROBE)
        self.ops += 1
        self._last = None

    def encode(self, flag: bool) -> None:
        """Probe := |flag> (a classical verdict stored in the probe)."""
        self.sense(math.pi if flag else 0.0)

    def copy_to_ancilla(self) -> None:
        """CNOT(probe -> ancilla) without a measurement: the ancilla carries the probe's Z
        bit (the probe is a Z eigenstate after a readout), so the ancilla, not the probe,
        is what leaves the sensing QCU."""
        self.register.apply(CNOT, PROBE, ANCILLA)
        self.ops += 1

    def demolition_readout(self) -> int:
        """A readout that is not QND: the probe itself is measured and left in |0>."""
        bit = int(self.register.measure(PROBE, self.rng))
        if bit:
            self.register.apply(X, PROBE)
        self.measurements += 1
        self._last = None
        return bit

    def x_readout(self) -> int:
        """A measurement of the probe's X: QND for X, not for the Z a verdict is kept in."""
        self.register.apply(H, PROBE)
        bit = int(self.register.measure(PROBE, self.rng))
        self.register.apply(H, PROBE)
        self.measurements += 1
        self._last = None
        return bit

    def qnd_readout(self) -> int:
        """CNOT(probe -> ancilla), measure the ancilla (misassigned with eps), reset it;
        the readout flips the probe with probability q."""
        self.register.apply(CNOT, PROBE, ANCILLA)
        bit = int(self.register.measure(ANCILLA, self.rng))
        if bit:
            self.register.apply(X, ANCILLA)
        if self.rng.random() < self.model.flip:
            self.register.apply(X, PROBE)
            self.demolitions += 1
        recorded = bit ^ int(self.rng.random() < self.model.readout_error)
        self.readouts += 1
        self.measurements += 1
        if self._last is not None:
            self.pairs += 1
            self.disagreements += int(recorded != self._last)
        self._last = recorded
        return recorded

    def majority_readout(self, repeats: int = 3) -> int:
        """``repeats`` (odd) QND readouts, the majority bit."""
        if repeats < 1 or repeats % 2 == 0:
            raise ValueError(f"repeats must be odd and >= 1, got {repeats!r}")
        ones = sum(self.qnd_readout() for _ in range(repeats))
        return int(2 * ones > repeats)
