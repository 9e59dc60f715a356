"""Cascade (robot.tasks.qkd.cascade): it corrects, it backtracks, and it leaks at most
1.2 n h(Q) at Q = 2-5% on fixed seeds (the issue's bound; docs/comms.md has the table)."""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.robot.tasks.qkd.cascade import CascadeBob, alice_parities, block_sizes, reconcile


def pair(n: int, q: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng([seed, n, int(q * 1000)])
    alice = rng.integers(2, size=n)
    return alice, alice ^ (rng.random(n) < q)


@pytest.mark.parametrize("n", [4000, 10_000])
@pytest.mark.parametrize("q", [0.02, 0.03, 0.04, 0.05])
def test_the_leak_is_at_most_1_2_times_the_shannon_limit(n: int, q: float) -> None:
    effs = []
    for seed in range(5):
        alice, bob = pair(n, q, seed)
        r = reconcile(alice, bob, seed, block_sizes(q, n))
        assert r.errors_left == 0 and np.array_equal(r.key, alice)
        assert r.errors_before > 0
        effs.append(r.efficiency())
    # measured (docs/comms.md): 1.13-1.19; the bound leaves ~0.01-0.07 of margin
    assert max(effs) <= 1.2, effs
    assert min(effs) > 1.0  # no reconciliation beats the Shannon limit on these sizes


def test_later_flips_send_it_back_to_earlier_passes() -> None:
    alice, bob = pair(10_000, 0.05, 1)
    corrector = CascadeBob(bob.copy(), 7, block_sizes(0.05, 10_000))
    while not corrector.done:
        corrector.receive(alice_parities(alice, 7, corrector.asks, 4))
    assert corrector.backtracks > 0  # the cascade: blocks of earlier passes made odd again
    assert np.array_equal(corrector.key, alice)
    assert corrector.flips == np.count_nonzero(alice != bob)  # every flip removed one error


def test_the_yan_schedule_leaks_less_and_talks_more() -> None:
    alice, bob = pair(10_000, 0.03, 2)
    original = reconcile(alice, bob, 3, block_sizes(0.03, 10_000, "original"))
    yan = reconcile(alice, bob, 3, block_sizes(0.03, 10_000, "yan"))
    assert yan.errors_left == original.errors_left == 0
    assert yan.leaked < original.leaked and yan.rounds > original.rounds


def test_parities_that_fit_no_key_are_refused_not_looped_on() -> None:
    alice, bob = pair(2000, 0.03, 4)
    corrector = CascadeBob(bob.copy(), 1, block_sizes(0.03, 2000))
    with pytest.raises(ValueError, match="does not converge"):
        for _ in range(10_000):
            answers = alice_parities(alice, 1, corrector.asks, 4)
            if corrector.rounds == 0:
                answers[0] ^= 1  # a block parity altered in transit
            corrector.receive(answers)
    with pytest.raises(ValueError, match="outside"):
        alice_parities(alice, 1, [(0, 5, 2001)], 4)


def test_bobs_requests_show_the_error_parity_of_every_block_so_they_count_as_leaked() -> None:
    """After Alice's block parities, Bob searches exactly the blocks where the errors'
    parity is odd: his next request is one bit per parity about the errors, which
    cascade.leak_ec counts beside Alice's."""
    import numpy as np

    from qubot_fleet.robot.tasks.qkd.cascade import CascadeBob, alice_parities, leak_ec

    rng = np.random.default_rng(4)
    alice = rng.integers(2, size=2000)
    errors = (rng.random(2000) < 0.03).astype(np.int64)
    bob = CascadeBob((alice ^ errors).copy(), seed=9, sizes=[25, 50, 100, 200])
    blocks = bob.asks
    bob.receive(alice_parities(alice, 9, blocks, 4))
    searched = {lo for _p, lo, _hi in bob.asks}  # the first half of each searched block
    odd = {lo for _p, lo, hi in blocks if errors[lo:hi].sum() % 2 == 1}
    assert searched == odd and 0 < len(odd) < len(blocks)
    assert leak_ec(bob.leaked) == 2 * bob.leaked
