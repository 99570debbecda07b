"""The compiled cascade on level rows where a frozen row's projection is round-off.

``data/cascade_roundoff_coupling.npz`` holds the assembled level rows (``A, b, C, l, u, me, mi``
and the cascade options) of four control steps of the random-stack test of ``test_fused.py``
(seed 31, trials 264 and 472), each twice: from the Python planar model and from the compiled
one (the rows differ by at most 4.4e-16). In all of them the top level is a single inequality
row on one coordinate (met at the optimum, not infeasible) and a lower level's equality row is
parallel to it, so the frozen row's products with that level's flat coordinates are exactly zero
in exact arithmetic and ~1e-17 in floating point. Before the fix the core kept those products as
a coupling: its level QP (correctly, for the data it was given) met the frozen row by moving the
flat coordinates by ~1e17, every higher level was then lost to rounding of that size (the top
row violated by 670, the next level's residual 1870 or 1355 depending on the last bit of the
Jacobian, the velocities 1.2e4 apart) and every per-QP KKT certificate held. The Python cascade,
quadprog and the suite's certified lexicographic reference all agree on the optimum.
"""

from __future__ import annotations

from pathlib import Path

import hierarchy_suite as hs
import numpy as np
import pytest

from dexik.solvers import compiled
from dexik.solvers.compiled import CompiledHqpSolver
from dexik.solvers.hqp import HqpSolver

pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")

DATA = np.load(Path(__file__).parent / "data" / "cascade_roundoff_coupling.npz")
CASES = sorted({k.split("_")[0] for k in DATA.files})
MODELS = ("python_model", "compiled_model")


def _flat(case: str, model: str) -> tuple:
    key = f"{case}_{model}"
    return tuple(DATA[f"{key}_{name}"] for name in ("A", "b", "C", "l", "u", "me", "mi"))


def _levels(flat: tuple) -> list[hs.Level]:
    return hs.split_levels(*flat)


def _core_answer(case: str, model: str) -> np.ndarray:
    opts = DATA[f"{case}_options"]
    damping, rank_tol, band, tol, min_norm = (float(v) for v in opts)
    ok, x, *_rest, reason = compiled._core.hqp_cascade(
        *_flat(case, model), damping, rank_tol, band, tol, bool(min_norm), True
    )
    assert ok, reason
    return np.asarray(x)


@pytest.mark.parametrize("case", CASES)
def test_fixture_is_the_documented_case(case: str) -> None:
    levels = _levels(_flat(case, "python_model"))
    other = _levels(_flat(case, "compiled_model"))
    # two models' rows: equal to the last bits
    for a, b in zip(levels, other, strict=True):
        for p, q in zip(a, b, strict=True):
            np.testing.assert_allclose(p, q, rtol=1e-15, atol=1e-15)
    # a top level of one inequality row on one coordinate, and a later equality row on the
    # same coordinate only (parallel to it)
    top_C = levels[0][2]
    assert levels[0][0].shape[0] == 0 and top_C.shape[0] == 1
    (col,) = np.flatnonzero(top_C[0])
    parallel = [
        k
        for k, lev in enumerate(levels[1:], 1)
        for row in lev[0]
        if np.flatnonzero(row).tolist() == [col]
    ]
    assert parallel


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", CASES)
def test_core_answer_is_the_lexicographic_optimum(case: str, model: str) -> None:
    pytest.importorskip("quadprog")  # the suite's independent reference ([backends] extra)
    levels = _levels(_flat(case, model))
    n = levels[0][2].shape[1]
    h = hs.Hierarchy(0, n, levels, ())
    x_ref = hs.reference(h)
    assert x_ref is not None
    x = _core_answer(case, model)
    assert hs.judge(h, x_ref, x) == "optimal"
    # the top row is met (it was violated by ~670 before the fix)
    assert float(hs.level_violations(levels[0], x).max()) <= 1e-9 * (1.0 + float(np.abs(x).max()))
    # the same answer as the Python cascade and quadprog through dexik's cascade
    rows = hs.to_rows(levels)
    for solver in (HqpSolver("default"), HqpSolver("quadprog")):
        v = solver.solve(rows).velocity
        assert hs.judge(h, x_ref, v) == "optimal"
    res = CompiledHqpSolver().solve(rows)
    assert res.info["engine"] == "compiled"
    assert hs.judge(h, x_ref, res.velocity) == "optimal"


@pytest.mark.parametrize("case", CASES)
def test_last_bit_of_the_jacobian_does_not_move_the_answer(case: str) -> None:
    """The two models' rows (1e-16 apart) gave velocities up to 1.2e4 apart before the fix."""
    xa, xb = (_core_answer(case, m) for m in MODELS)
    assert float(np.abs(xa - xb).max()) <= 1e-8 * (1.0 + float(np.abs(xb).max()))
