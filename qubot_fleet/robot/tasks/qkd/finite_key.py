"""How many secret bits a finite BB84 block holds: a published finite-key bound, term by term.

The bound is Theorem 2, Eq. (2), of M. Tomamichel, C. C. W. Lim, N. Gisin, R. Renner,
"Tight finite-key analysis for quantum cryptography", Nat. Commun. 3, 634 (2012)
(arXiv:1103.4130), in the paper's symbols:

    l  <=  n (q - h(Q_tol + mu))  -  leak_EC  -  log2( 2 / (eps_sec^2 eps_cor) )

    mu  =  sqrt( (n + k) / (n k)  *  (k + 1) / k  *  ln(1 / eps) ),   eps = eps_sec / 4

- n: raw key bits (sifted bits kept for the key), k: sifted bits disclosed for parameter
  estimation (the sample), N = n + k the sifted block;
- q: the source's preparation quality, q = -log2 max |<psi_X|psi_Z>|^2 = 1 for BB84's
  diagonal qubit bases (as here: `quantum.channel.bb84_states`);
- h: the binary entropy, taken as 1 above 1/2 (the paper's footnote);
- Q_tol: the tolerated QBER; mu the statistical fluctuation of the phase error on the n
  key bits around the error rate seen on the k sample bits (Serfling's bound for sampling
  without replacement, the paper's Supplementary Note 2);
- leak_EC: every bit error correction discloses about the raw key.  Here that is
  `cascade.leak_ec`: Alice's Cascade parities and, as many again, the outcomes of Bob's
  parity comparisons, which his next request shows (which blocks he searches, which half
  he asks next); plus the bits of the verification tag (`auth.verification_tag_bits`).
  The paper counts the verification hash, ceil(log2(1/eps_cor)) bits, inside the
  log2(2/eps_cor) of the last term; we subtract our tag's bits again in leak_EC, which is
  conservative by about log2(1/eps_cor) bits;
- eps_sec: the secrecy, eps_cor: the correctness of the key (the protocol is
  (eps_sec + eps_cor)-secure).

Q_tol is fixed before the run (`QkdParams.qber_tolerance`): the protocol aborts when the
sample's error rate lambda exceeds it, and the key length is computed at Q_tol, never at
lambda (a tolerance chosen after seeing the sample is not what the bound is about).

Which split of eps_sec the two eps_sec terms use (`EPS_SPLIT`): the secrecy is the sum of
twice the smoothing parameter eps (the smooth min-entropy, in purified distance, costs
2 eps in trace distance) and the privacy amplification's eps_PA (the leftover hash lemma:
l <= H_min^eps - 2 log2(1 / (2 eps_PA))).  We take eps_PA = eps_sec / 2, which turns
2 log2(1 / (2 eps_PA)) into the paper's 2 log2(1 / eps_sec) and with the verification's
log2(2 / eps_cor) gives its log2(2 / (eps_sec^2 eps_cor)); then 2 eps = eps_sec / 2, so
eps = eps_sec / 4, and Serfling's tail eps^2 gives ln(1 / eps) = ln(4 / eps_sec) inside mu.
Eq. (2) as printed has ln(2 / eps_sec) there, i.e. eps = eps_sec / 2, whose three terms add
up to 1.5 eps_sec; the split here adds up to eps_sec exactly, at 0.2-3.6% of l.

What this implementation does not take from the paper: the paper's protocol is
asymmetric (key bits from one basis, the sample from the other, probabilities p_x, p_z);
ours is symmetric BB84 with a random sample of the sifted bits, the random-sampling setting
Serfling's bound describes.  Only arithmetic lives here: no protocol state, no messages.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

__all__ = [
    "BOUND",
    "EPS_SPLIT",
    "PREPARATION_QUALITY",
    "FiniteKey",
    "binary_entropy",
    "fluctuation",
    "key_length",
    "min_sifted_length",
    "sample_size",
    "truncated_entropy",
]

BOUND = "Tomamichel, Lim, Gisin, Renner, Nat. Commun. 3, 634 (2012), Eq. (2)"
PREPARATION_QUALITY = 1.0  # q for BB84's two diagonal qubit bases
_MAX_SIFTED = 10**12  # the search for a minimum block gives up beyond this


@dataclass(frozen=True)
class EpsSplit:
    """How eps_sec is shared: 2 smoothing + privacy amplification = eps_sec (module doc)."""

    smoothing: float  # eps / eps_sec
    privacy_amplification: float  # eps_PA / eps_sec

    def total(self) -> float:
        return 2 * self.smoothing + self.privacy_amplification


EPS_SPLIT = EpsSplit(smoothing=0.25, privacy_amplification=0.5)


def binary_entropy(p: float) -> float:
    """h(p) = -p log2 p - (1 - p) log2 (1 - p), 0 at the ends."""
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return -p * math.log2(p) - (1 - p) * math.log2(1 - p)


def truncated_entropy(x: float) -> float:
    """h(x) for x <= 1/2, and 1 above (the paper's footnote: no more than a bit per bit)."""
    return binary_entropy(x) if x <= 0.5 else 1.0


def fluctuation(n: int, k: int, eps_sec: float) -> float:
    """mu = sqrt((n + k)/(n k) * (k + 1)/k * ln(1/eps)), eps = EPS_SPLIT.smoothing * eps_sec."""
    if n <= 0 or k <= 0:
        return math.inf
    return math.sqrt((n + k) / (n * k) * (k + 1) / k * math.log(1.0 / (EPS_SPLIT.smoothing * eps_sec)))


def sample_size(sifted: int, fraction: float) -> int:
    """k: the sifted bits disclosed to estimate the QBER (at least one when there are any)."""
    return max(1, int(round(fraction * sifted))) if sifted else 0


@dataclass(frozen=True)
class FiniteKey:
    """Every term of Eq. (2) for one block, so a result can show how its length came about."""

    bound: str
    n: int  # raw key bits
    k: int  # sample bits
    qber_tol: float  # Q_tol, fixed before the run
    mu: float
    entropy: float  # h(Q_tol + mu), truncated at 1
    privacy: float  # n (q - h(Q_tol + mu))
    leak_ec: int
    log_term: float  # log2(2 / (eps_sec^2 eps_cor)) = 2 log2(1 / (2 eps_PA)) + log2(2 / eps_cor)
    epsilon_sec: float
    epsilon_cor: float
    length: int  # floor of the bound, at least 0

    def as_dict(self) -> dict[str, Any]:
        return {k: (float(f"{v:.10g}") if isinstance(v, float) else v) for k, v in asdict(self).items()}


def key_length(
    n: int, k: int, qber_tol: float, leak_ec: int, eps_sec: float, eps_cor: float, q: float = PREPARATION_QUALITY
) -> FiniteKey:
    """The secret key length Eq. (2) allows, with its terms."""
    if not (0 < eps_sec < 1 and 0 < eps_cor < 1):
        raise ValueError(f"epsilons must be in (0, 1), got eps_sec={eps_sec}, eps_cor={eps_cor}")
    mu = fluctuation(n, k, eps_sec)
    h = truncated_entropy(qber_tol + mu)
    privacy = n * (q - h) if n > 0 else 0.0
    log_term = 2 * math.log2(1.0 / (2 * EPS_SPLIT.privacy_amplification * eps_sec)) + math.log2(2.0 / eps_cor)
    value = privacy - leak_ec - log_term
    length = max(0, int(math.floor(value))) if math.isfinite(value) else 0
    return FiniteKey(BOUND, n, k, qber_tol, mu, h, privacy, int(leak_ec), log_term, eps_sec, eps_cor, length)


def min_sifted_length(
    qber: float,
    eps_sec: float,
    eps_cor: float,
    fraction: float,
    efficiency: float,
    extra_leak: int = 0,
    qber_tol: float | None = None,
) -> int | None:
    """The smallest sifted block N that leaves at least one key bit at this QBER.

    The block is split as the protocol splits it (k = sample_size(N, fraction), n = N - k),
    the bound is taken at `qber_tol` (default: the QBER itself) and error correction is
    assumed to disclose efficiency * n * h(qber) bits plus `extra_leak` (the verification
    tag): pass the efficiency of the whole leak (`cascade.LEAK_EFFICIENCY`).  None when no
    block size gives a key: the asymptotic rate 1 - h(qber_tol) - efficiency h(qber) is
    not positive.
    """
    tol = qber if qber_tol is None else qber_tol
    if 1.0 - binary_entropy(tol) - efficiency * binary_entropy(qber) <= 0.0 or tol >= 0.5:
        return None

    def length(sifted: int) -> int:
        k = sample_size(sifted, fraction)
        n = sifted - k
        leak = int(math.ceil(efficiency * n * binary_entropy(qber))) + extra_leak
        return key_length(n, k, tol, leak, eps_sec, eps_cor).length

    hi = 16
    while length(hi) < 1:
        hi *= 2
        if hi > _MAX_SIFTED:
            return None
    lo = hi // 2  # length(lo) < 1 <= length(hi); the length grows with the block
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if length(mid) >= 1:
            hi = mid
        else:
            lo = mid
    return hi
