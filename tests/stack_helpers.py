"""Random equality stacks and the lexicographic least-squares reference shared by the CLIK tests."""

from __future__ import annotations

import numpy as np


def random_matrix(rng: np.random.Generator, m: int, n: int, rank: int | None = None) -> np.ndarray:
    """m x n Gaussian matrix, of the given rank if ``rank`` is set."""
    if rank is None:
        return rng.standard_normal((m, n))
    return rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))


def lexicographic_reference(stack: list[tuple[np.ndarray, np.ndarray]], tol: float = 1e-9):
    """Minimum-norm lexicographic least squares with explicit null-space bases.

    x = x0 + Z z; at each level min ||J (x + Z z) - v|| over z by lstsq (minimum-norm z), then
    Z <- Z null(J Z). Rank decisions are absolute, relative to ||J||_F, to ignore round-off.
    """
    n = stack[0][0].shape[1]
    x = np.zeros(n)
    Z = np.eye(n)
    for J, v in stack:
        if Z.shape[1] == 0:
            break
        B = J @ Z
        U, s, Vt = np.linalg.svd(B, full_matrices=True)
        cut = tol * max(np.linalg.norm(J), 1e-300)
        r = int(np.sum(s > cut))
        z = Vt[:r].T @ ((U[:, :r].T @ (v - J @ x)) / s[:r])
        x = x + Z @ z
        Z = Z @ Vt[r:].T
    return x


def random_stack(rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """2-4 levels over 4-9 variables: full-rank, rank-deficient, dependent and conflicting."""
    n = int(rng.integers(4, 10))
    p = int(rng.integers(2, 5))
    stack = []
    previous: list[np.ndarray] = []
    for _ in range(p):
        m = int(rng.integers(1, 5))
        kind = rng.integers(0, 4)
        if kind == 0 or not previous:
            J = rng.standard_normal((m, n))
        elif kind == 1:  # rank-deficient task
            J = random_matrix(rng, m, n, int(rng.integers(0, m)) if m > 1 else 0)
        elif kind == 2:  # partly dependent on the tasks above
            P = np.vstack(previous)
            J = rng.standard_normal((m, P.shape[0])) @ P
            J[0] += rng.standard_normal(n)
        else:  # fully dependent on the tasks above (contributes nothing)
            P = np.vstack(previous)
            J = rng.standard_normal((m, P.shape[0])) @ P
        v = rng.standard_normal(m)
        stack.append((J, v))
        previous.append(J)
    return stack
