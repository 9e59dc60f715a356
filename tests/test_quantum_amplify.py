"""Amplitude amplification (quantum/grover.py) against a step-by-step reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.quantum.grover import amplify, grover_iterations_cap, optimal_iterations


def _reference(psi: np.ndarray, good: int, j: int, about: np.ndarray) -> np.ndarray:
    """One reflection at a time, exactly as the definition reads."""
    psi = psi / np.linalg.norm(psi)
    s = about / np.linalg.norm(about)
    for _ in range(j):
        psi = psi.astype(complex)
        psi[good] *= -1
        psi = 2 * s * np.vdot(s, psi) - psi
    return psi


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 16, 33])
def test_amplify_matches_reference_from_arbitrary_states(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(10):
        psi = rng.normal(size=n) + 1j * rng.normal(size=n)
        about = rng.normal(size=n) + 1j * rng.normal(size=n)
        good = int(rng.integers(n))
        j = int(rng.integers(0, 12))
        np.testing.assert_allclose(amplify(psi, good, j, about), _reference(psi, good, j, about), atol=1e-12)
        np.testing.assert_allclose(amplify(psi, good, j), _reference(psi, good, j, np.ones(n)), atol=1e-12)
        real = amplify(psi.real, good, j)
        assert real.dtype == np.float64
        np.testing.assert_allclose(real, _reference(psi.real, good, j, np.ones(n)), atol=1e-12)


def test_amplify_about_parallel_to_good() -> None:
    rng = np.random.default_rng(5)
    psi = rng.normal(size=6)
    about = np.zeros(6)
    about[2] = 1.0
    np.testing.assert_allclose(amplify(psi, 2, 3, about), _reference(psi, 2, 3, about), atol=1e-12)


def test_amplify_uniform_closed_form_for_many_iterations() -> None:
    """Far beyond the cap the closed form still tracks the step-by-step product."""
    rng = np.random.default_rng(3)
    psi = rng.normal(size=50) + 1j * rng.normal(size=50)
    np.testing.assert_allclose(amplify(psi, 7, 333), _reference(psi, 7, 333, np.ones(50)), atol=1e-11)


def test_amplify_broadcasts_over_leading_axes() -> None:
    rng = np.random.default_rng(7)
    psi = rng.normal(size=(5, 3, 8))
    good = rng.integers(8, size=(5, 3))
    its = rng.integers(0, 5, size=(3,))
    out = amplify(psi, good, its)
    assert out.shape == (5, 3, 8)
    for x in range(5):
        for y in range(3):
            np.testing.assert_allclose(out[x, y], _reference(psi[x, y], good[x, y], its[y], np.ones(8)), atol=1e-12)


def test_four_actions_one_iteration_is_certain() -> None:
    assert grover_iterations_cap(4) == 1
    out = amplify(np.full(4, 0.5), 3, grover_iterations_cap(4))
    assert abs(out[3]) ** 2 == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("n", [4, 5, 16, 100, 1000, 2**20])
def test_cap_is_last_increasing_iteration(n: int) -> None:
    theta = math.asin(1 / math.sqrt(n))
    cap = grover_iterations_cap(n)
    assert (2 * cap + 1) * theta <= math.pi / 2 + 1e-12 < (2 * cap + 3) * theta
    assert optimal_iterations(n) in (cap, cap + 1)


def test_amplify_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="good"):
        amplify(np.ones(4), 4, 1)
    with pytest.raises(ValueError, match="iterations"):
        amplify(np.ones(4), 0, -1)
    with pytest.raises(ValueError, match="norm"):
        amplify(np.zeros(4), 0, 1)
    with pytest.raises(ValueError, match="about"):
        amplify(np.ones(4), 0, 1, np.ones(3))
    with pytest.raises(ValueError, match="n_items"):
        grover_iterations_cap(0)
