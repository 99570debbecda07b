"""Level QPs the core used to decline: a level row whose projection on the QP's coordinates is
round-off (or exactly zero) with a bound the current point does not meet.

``data/fused_declined_cascades.npz`` holds the assembled level rows (``A, b, C, l, u, me, mi``;
default cascade options) of the first step of each of the nine random stacks of
``test_fused.py``'s HQP random-stack test (seed 31) that the fused step declined before the fix
(27 of 3000 steps: each stack's three steps), with the reason the core gave
(``"level k: constraint violated"``). In every case one inequality row of a level is zero
(``0 >= 22.08``, a distance or centering row with no reach) or lies in the span of a higher
equality level, so the QP row is ``[~0, -1]`` on (coordinates, slack). Once that row is held,
the null-space basis ``Z`` of the working rows has every column in the flat coordinates (no
curvature) up to 1e-16 in the slack; the active-set step's least-squares problem ``D Z u = -w``
(``D = diag(sqrt(h))``) was all round-off, and its rank cutoff, relative to the largest column
of ``D Z`` only, kept it: a step of ~1e17 in the flat coordinates, then the KKT certificate
(correctly) refused the point. The cutoff now also has an absolute floor (1e-13 max sqrt(h):
``Z`` has orthonormal columns); the step is zero, the slack takes the violation, and the answer
is certified. The suite's independent reference (quadprog, in the full space) and the Python
cascade agree.
"""

from __future__ import annotations

from pathlib import Path

import hierarchy_suite as hs
import numpy as np
import pytest

from dexik.solvers import compiled
from dexik.solvers.hqp import HqpSolver

pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")

DATA = np.load(Path(__file__).parent / "data" / "fused_declined_cascades.npz")
CASES = [f"c{j}" for j in range(int(DATA["count"]))]


def _flat(case: str) -> tuple:
    return tuple(DATA[f"{case}_{name}"] for name in ("A", "b", "C", "l", "u", "me", "mi"))


def _levels(flat: tuple) -> list[hs.Level]:
    return hs.split_levels(*flat)


def _core(case: str) -> tuple[bool, np.ndarray | None, str]:
    ok, x, *_rest, reason = compiled._core.hqp_cascade(
        *_flat(case), 0.0, 1e-9, 1e-11, 1e-8, True, True
    )
    return bool(ok), None if x is None else np.asarray(x), str(reason)


@pytest.mark.parametrize("case", CASES)
def test_fixture_is_the_documented_case(case: str) -> None:
    assert str(DATA[f"{case}_reason"]).endswith("constraint violated")
    k = int(str(DATA[f"{case}_reason"]).split()[1].rstrip(":"))
    levels = _levels(_flat(case))
    C = levels[k][2]
    # a row of the declined level that is zero, or in the span of the higher equality rows
    higher = [lev[0] for lev in levels[:k] if lev[0].shape[0]]
    H = np.vstack(higher) if higher else np.zeros((0, C.shape[1]))
    in_span = []
    for row in C:
        if H.shape[0]:
            coef = np.linalg.lstsq(H.T, row, rcond=None)[0]
            dist = float(np.linalg.norm(H.T @ coef - row))
        else:
            dist = float(np.linalg.norm(row))
        in_span.append(dist <= 1e-12 * (1.0 + float(np.linalg.norm(row))))
    assert any(in_span)


@pytest.mark.parametrize("case", CASES)
def test_core_certifies_the_lexicographic_optimum(case: str) -> None:
    ok, x, reason = _core(case)
    assert ok, reason
    assert x is not None and np.isfinite(x).all()
    levels = _levels(_flat(case))
    n = levels[0][0].shape[1]
    rows = hs.to_rows(levels)
    v = HqpSolver("default").solve(rows).velocity  # the Python cascade (DAQP, certified)
    assert float(np.abs(x - v).max()) <= 1e-7 * (1.0 + float(np.abs(v).max()))
    pytest.importorskip("quadprog")  # the suite's independent reference ([backends] extra)
    h = hs.Hierarchy(0, n, levels, ())
    x_ref = hs.reference(h)
    assert x_ref is not None
    assert hs.judge(h, x_ref, x) == "optimal"
