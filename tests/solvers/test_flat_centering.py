"""bar_hqp steps where the centering level is flat on the face of the hard rows: the exact
lexicographic optimum, and the cascades held to it.

``data/bar_hqp_flat_centering.npz`` holds the assembled level rows (``A, b, C, l, u, me, mi``),
the state ``x`` and the fused step's velocity ``v`` of five control steps of
``configs/bar_hqp.yaml`` (engine auto, dt 1 ms; t = 9.010, 9.250, 13.298, 13.334, 13.364,
13.340 s).
The levels are: rate bounds (22 inequality rows), the object pose (12 equalities), q3 <= pi/2 and
d13 >= 0.3 (2 inequality rows, both at their bound), centering (2 equalities, in conflict:
residual ~2.1). At the optimum the rate bound of theta_3 and the two limit rows are active; on
that face (within the object-pose rows) the centering rows have one singular value of 6e-9 to
8e-9 (the stacked object-pose and centering rows are well conditioned, sigma_min ~2e-4): moving
the velocity by 0.04 along that direction changes the centering residual by ~1e-11 and the
centering task's value ``A_3 x`` by ~3e-10, which the minimum-norm level cannot undo (``A_3 x``
is frozen by then). An error of 1e-11..1e-10 in the levels above (a relaxation band) or a
multiplier of the wrong sign of ~1e-9 accepted in the centering QP therefore moves the answer
by 0.01..0.04. On these rows the cascade on quadprog (``HqpSolver("quadprog")``, the
benchmarks' tight reference) stops 0.036..0.039 away at t >= 13.298 (its centering QP accepted
with a stationarity residual of 3.1e-10 under a certificate tolerance of 2.1e-9; its answer,
moved onto its active face exactly, holds qB3's rate bound with a multiplier of -1.8e-9, and
its centering residual is 6e-12 worse than the optimum's), and
the suite's certified reference (:func:`hierarchy_suite.reference`, frozen bounds widened by
1e-10) 0.013..0.021 away at t = 9.01, 9.25 (it meets the rate bound of theta_3 only to 1.5e-10).
At t = 13.340 s the Python cascade on the default backend (DAQP) did the same as the quadprog
one (0.038 away; its centering QP accepted with a stationarity residual of 2.1e-10 under a
certificate tolerance of 2.1e-9). ``qp_backends._certify`` now compares an answer certified
with a stationarity residual above 1e-12 with the cold refinement's point (which reaches the
optimum here) and keeps the lower objective: both Python cascades are held to the reference
as the compiled one is.

The reference here, :func:`_exact_lexicographic`, shares no code with dexik: a primal
active-set method in the full space, started at an exactly feasible point, whose every accepted
face minimizer has stationarity and multiplier signs certified against its own round-off; it
solves the centering level with the rows above held *exactly* (their optimal value is 0: every
row is met), then the minimum norm with the centering value frozen. The compiled cascade (and
the fused step) are within 1.4e-6 of it on every case (the 1e-11 band of their frozen rows,
amplified ~1e5); the test holds them to 1e-5.
"""

from __future__ import annotations

from pathlib import Path

import hierarchy_suite as hs
import numpy as np
import pytest

from dexik.solvers import compiled
from dexik.solvers.compiled import CompiledHqpSolver
from dexik.solvers.hqp import HqpSolver

DATA = np.load(Path(__file__).parent / "data" / "bar_hqp_flat_centering.npz")
CASES = [f"c{j}" for j in range(int(DATA["count"]))]


def _levels(case: str) -> list[hs.Level]:
    return hs.split_levels(*(DATA[f"{case}_{n}"] for n in ("A", "b", "C", "l", "u", "me", "mi")))


def _null(M: np.ndarray, n: int) -> np.ndarray:
    if M.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = np.linalg.svd(M, full_matrices=True)
    return Vt[int(np.sum(s > 1e-13 * max(1.0, s[0]))) :].T


def _active_set_ls(
    R: np.ndarray,
    t: np.ndarray,
    E: np.ndarray,
    e: np.ndarray,
    C: np.ndarray,
    l: np.ndarray,
    u: np.ndarray,
    x0: np.ndarray,
) -> np.ndarray:
    """``min ||R x - t||^2  s.t.  E x = e, l <= C x <= u`` from ``x0`` (feasible), primal active
    set; rows constant on ``E x = e`` are left out (they cannot move). Returns a certified
    minimizer: stationary on its face, multipliers of the right sign, both to 1e3 times the
    stationarity residual's round-off."""
    n = x0.size
    live = np.linalg.norm(C @ _null(E, n), axis=1) > 1e-12 * (1.0 + np.linalg.norm(C, axis=1))
    C, l, u = C[live], l[live], u[live]
    x = x0.copy()
    cx = C @ x
    W = {
        i: ("u" if u[i] - cx[i] < 1e-12 * (1.0 + abs(u[i])) else "l")
        for i in range(C.shape[0])
        if min(cx[i] - l[i], u[i] - cx[i]) < 1e-12 * (1.0 + abs(cx[i]))
    }
    for _ in range(200):
        idx = sorted(W)
        Eq = np.vstack([E, C[idx]])
        N = _null(Eq, n)
        p = N @ -np.linalg.lstsq(R @ N, R @ x - t, rcond=1e-15)[0] if N.shape[1] else np.zeros(n)
        if np.linalg.norm(p) > 1e-14 * (1.0 + np.linalg.norm(x)):
            cp, cx = C @ p, C @ x
            alpha, block = 1.0, None
            for i in range(C.shape[0]):
                if i in W:
                    continue
                if cp[i] > 0.0 and np.isfinite(u[i]):
                    a = max(u[i] - cx[i], 0.0) / cp[i]
                    if a < alpha:
                        alpha, block = a, (i, "u")
                elif cp[i] < 0.0 and np.isfinite(l[i]):
                    a = min(l[i] - cx[i], 0.0) / cp[i]
                    if a < alpha:
                        alpha, block = a, (i, "l")
            x = x + alpha * p
            if block is not None:
                W[block[0]] = block[1]
                continue
        g = 2.0 * R.T @ (R @ x - t)
        nu = np.linalg.lstsq(Eq.T, -g, rcond=None)[0]
        res = float(np.linalg.norm(Eq.T @ nu + g))
        lam = nu[E.shape[0] :]
        signed = np.array([lam[k] if W[i] == "u" else -lam[k] for k, i in enumerate(idx)])
        tol = 1e3 * max(res, 1e-16 * float(np.linalg.norm(g)))
        if signed.size == 0 or float(signed.min()) >= -tol:
            assert res <= 1e-6 * (1.0 + float(np.linalg.norm(g)))
            return x
        del W[idx[int(np.argmin(signed))]]
    raise AssertionError("the active-set reference did not converge")


def _exact_lexicographic(levels: list[hs.Level], start: np.ndarray) -> np.ndarray:
    """The lexicographic optimum of the fixture's four levels (see the module docstring),
    started from ``start`` moved onto its active face exactly."""
    (_, _, C0, l0, u0), (A1, b1, *_), (_, _, C2, l2, u2), (A3, b3, *_) = levels
    C, l, u = np.vstack([C0, C2]), np.concatenate([l0, l2]), np.concatenate([u0, u2])
    cx = C @ start
    up, lo = np.flatnonzero(u - cx < 1e-9), np.flatnonzero(cx - l < 1e-9)
    Eq = np.vstack([A1, C[up], C[lo]])
    eq = np.concatenate([b1, u[up], l[lo]])
    x0 = start + np.linalg.lstsq(Eq, eq - Eq @ start, rcond=None)[0]
    x3 = _active_set_ls(A3, b3, A1, b1, C, l, u, x0)
    n = start.size
    E = np.vstack([A1, A3])
    return _active_set_ls(np.eye(n), np.zeros(n), E, E @ x3, C, l, u, x3)


def _violation(levels: list[hs.Level], x: np.ndarray) -> float:
    return max(float(hs.level_violations(levels[k], x).max()) for k in (0, 2))


@pytest.mark.parametrize("case", CASES)
def test_fixture_is_the_documented_case(case: str) -> None:
    levels = _levels(case)
    assert [lev[0].shape[0] for lev in levels] == [0, 12, 0, 2]
    assert [lev[2].shape[0] for lev in levels] == [22, 0, 2, 0]
    x = DATA[f"{case}_v"]
    A1, A3 = levels[1][0], levels[3][0]
    C = np.vstack([levels[0][2], levels[2][2]])
    l, u = (
        np.concatenate([levels[0][3], levels[2][3]]),
        np.concatenate([levels[0][4], levels[2][4]]),
    )
    cx = C @ x
    act = np.minimum(cx - l, u - cx) < 1e-9
    # theta_3's rate bound (row 17) and both limit rows (22, 23) active at the answer
    assert np.flatnonzero(act)[:3].tolist() == [17, 22, 23]
    sv = np.linalg.svd(A3 @ _null(np.vstack([A1, C[act]]), x.size), compute_uv=False)
    # one direction of the face barely seen by the centering rows, above the rank cutoff
    assert 1e-9 * np.linalg.norm(A3) < sv[0] < 1e-7
    assert float(np.linalg.svd(np.vstack([A1, A3]), compute_uv=False)[-1]) > 1e-4


@pytest.mark.parametrize("case", CASES)
def test_exact_reference_is_lexicographically_optimal(case: str) -> None:
    levels = _levels(case)
    x = _exact_lexicographic(levels, DATA[f"{case}_v"])
    assert _violation(levels, x) <= 1e-14
    assert float(np.linalg.norm(levels[1][0] @ x - levels[1][1])) <= 1e-13
    pytest.importorskip("quadprog")  # the [backends] extra
    # started from the Python cascade's answer on quadprog (0.01..0.04 away on some of these
    # rows, or the same point), the reference reaches the same optimum
    other = _exact_lexicographic(levels, HqpSolver("quadprog").solve(hs.to_rows(levels)).velocity)
    assert float(np.linalg.norm(other - x)) <= 1e-6


@pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")
@pytest.mark.parametrize("case", CASES)
def test_compiled_cascade_reaches_the_exact_optimum(case: str) -> None:
    levels = _levels(case)
    x_ref = _exact_lexicographic(levels, DATA[f"{case}_v"])
    res = CompiledHqpSolver().solve(hs.to_rows(levels))
    assert res.info["engine"] == "compiled"
    for v in (res.velocity, DATA[f"{case}_v"]):  # re-solved, and the fused step's own answer
        assert float(np.linalg.norm(v - x_ref)) <= 1e-5
        # the frozen rows' band: the hard rows met to 1e-11 (1 + |c x|)
        assert _violation(levels, v) <= 3e-11


@pytest.mark.parametrize("backend", ["default", "quadprog"])
@pytest.mark.parametrize("case", CASES)
def test_python_cascade_reaches_the_exact_optimum(case: str, backend: str) -> None:
    """Before the cold-refinement comparison of ``qp_backends._certify``: 0.036..0.039 off on
    quadprog at t = 13.298, 13.334, 13.364 s and 0.038 off on the default backend at 13.340 s
    (their centering QPs accepted with stationarity residuals of 2e-10..3e-10)."""
    if backend == "quadprog":
        pytest.importorskip("quadprog")  # the [backends] extra
    levels = _levels(case)
    x_ref = _exact_lexicographic(levels, DATA[f"{case}_v"])
    v = HqpSolver(backend).solve(hs.to_rows(levels)).velocity
    assert _violation(levels, v) <= 3e-11
    assert float(np.linalg.norm(v - x_ref)) <= 1e-5
