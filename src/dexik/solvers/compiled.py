"""The compiled core (``dexik._core``, C++ built by ``pip install -e .``) behind the solver objects.

:class:`CompiledHqpSolver` is an :class:`~dexik.solvers.hqp.HqpSolver` whose cascade runs in
one C++ call: the same lexicographic problem (the module docstring of :mod:`dexik.solvers.hqp`:
levels in the coordinates ``x = x_{k-1} + B [y; t]``, signed slacks, frozen rows with their
bands, rows with ``lower == upper`` frozen exactly, the final minimum-norm regularization), with
a level's equality rows by a Householder LQ/QR of ``A_k Z`` where it has full rank with a
certified margin (``sigma_min >= 1 / ||R^-1||_F`` above the rank threshold and
``1e-5 ||A_k||_F``), else by a one-sided Jacobi SVD, and every level QP solved by a dense primal active-set method of
the project's own (``src/cpp/qp.cpp``). Its QP needs no curvature on the flat coordinates ``t``
(the equality subproblems are least-squares problems solved by a rank-revealing QR), so there is
no ``mu`` bias to polish away, and its answer is accepted only when the KKT conditions hold:
stationarity ``diag(h) v + f + A^T lam = 0`` to 1e-9 relative, every row within the preset's
tolerance, multipliers of the right sign, inactive rows without multiplier; and the whole
answer only when every equality (and pinned) row keeps the value its level gave it and every
frozen inequality row stays in its band, to the preset's tolerance relative to
``||a||_1 ||x||_inf`` (a lower level that moved a higher one's rows is not certified, whatever
its own QP's certificate said). Products of a frozen row with a level's coordinates below
``64 eps ||g|| ||b_j||`` are round-off and taken as zero. A step the core
cannot certify (no convergence, a failed certificate) is solved by the Python cascade of the
parent class instead, and ``info["engine"]`` says which ran (``"compiled"`` or
``"python"``, with ``info["compiled_failure"]`` the core's reason). Validation of the rows (NaN,
bounds) and the reports are the parent's, so errors and reports are the Python path's.

:class:`CompiledClikSolver` is a :class:`~dexik.solvers.nullspace.ClikSolver` whose
``inverse="pinv"``, ``priority="augmented"`` resolution (eq. 13, with the ``"continuous"``
activation's blended projectors) runs in one C++ call; other options, weights and the
decentralized form take the Python path.

Both fall back to the Python path, whole, when the extension is not importable
(:func:`available`). Both take the task rows from Python; the whole step in one call (the
model and the rows of the built-in tasks too) is :mod:`dexik.solvers.fused`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from dexik._types import FloatArray
from dexik.exceptions import NumericalError
from dexik.solvers.hqp import HqpSolver, _Level
from dexik.solvers.nullspace import ClikSolver
from dexik.solvers.result import StepResult, step_status
from dexik.tasks.rows import LevelRows, stack_levels

logger = logging.getLogger(__name__)


try:
    from dexik import _core  # type: ignore[attr-defined]
except ImportError as exc:  # pragma: no cover - built by every install
    _core = None
    _IMPORT_ERROR: str = str(exc)
else:
    _IMPORT_ERROR = ""

__all__ = ["CompiledClikSolver", "CompiledHqpSolver", "available"]

#: the interface version of ``dexik._core`` this module speaks
ABI_VERSION = 1


def available() -> bool:
    """Whether the compiled core is importable and speaks this module's interface."""
    return _core is not None and getattr(_core, "ABI_VERSION", None) == ABI_VERSION


def _flat_levels(
    data: Sequence[_Level], n: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, Any, Any]:
    """Stack the assembled levels' rows (inequality rows with a finite bound only)."""
    A_parts: list[FloatArray] = []
    b_parts: list[FloatArray] = []
    C_parts: list[FloatArray] = []
    l_parts: list[FloatArray] = []
    u_parts: list[FloatArray] = []
    me = np.zeros(len(data), dtype=np.int64)
    mi = np.zeros(len(data), dtype=np.int64)
    for k, lev in enumerate(data):
        if lev.A.shape[0]:
            A_parts.append(lev.A)
            b_parts.append(lev.b)
            me[k] = lev.A.shape[0]
        if lev.C.shape[0]:
            if lev.bounded.all():
                C, lo, hi = lev.C, lev.l, lev.u
            else:
                rows = np.flatnonzero(lev.bounded)
                C, lo, hi = lev.C[rows], lev.l[rows], lev.u[rows]
            if C.shape[0]:
                C_parts.append(C)
                l_parts.append(lo)
                u_parts.append(hi)
                mi[k] = C.shape[0]

    def stack(parts: list[FloatArray], width: int | None) -> FloatArray:
        if not parts:
            return np.zeros((0, n)) if width is not None else np.zeros(0)
        out = np.concatenate(parts) if len(parts) > 1 else parts[0]
        return np.ascontiguousarray(out, dtype=np.float64)

    return (
        stack(A_parts, n),
        stack(b_parts, None),
        stack(C_parts, n),
        stack(l_parts, None),
        stack(u_parts, None),
        me,
        mi,
    )


class CompiledHqpSolver(HqpSolver):
    """:class:`~dexik.solvers.hqp.HqpSolver` with the cascade in the compiled core (see the
    module docstring); the constructor's parameters are the parent's. ``backend`` names the
    backend of the Python fallback; the core uses the backend preset's ``band`` and
    ``tolerance`` (``"daqp-hierarchical"`` always takes the Python path)."""

    def __init__(self, backend: str = "default", **kwargs: Any) -> None:
        super().__init__(backend, **kwargs)
        self._engine = "python"
        self._failure = "" if available() else f"compiled core not importable: {_IMPORT_ERROR}"

    def solve(self, levels: Sequence[LevelRows]) -> StepResult:
        self._engine = "python"
        result = super().solve(levels)
        result.info["engine"] = self._engine
        if self._engine != "compiled" and self._failure:
            result.info["compiled_failure"] = self._failure
        return result

    @property
    def on_core(self) -> bool:
        """Whether the cascade runs on the core (the extension importable, no damping, not the
        ``daqp-hierarchical`` preset); else every step takes the Python cascade."""
        return available() and self.damping <= 0.0 and self.preset.solver != "daqp-hierarchical"

    def _cascade(self, data: list[_Level], n: int) -> tuple[FloatArray, float, list[int], int, int]:
        if not self.on_core:
            # damped levels: not yet matched against the Python cascade, which solves them
            if available():
                self._failure = "damping > 0 is solved by the Python cascade"
            return super()._cascade(data, n)
        A, b, C, lo, hi, me, mi = _flat_levels(data, n)
        t0 = time.perf_counter()
        ok, x, ranks, n_qp, n_short, _iters, reason = _core.hqp_cascade(
            A,
            b,
            C,
            lo,
            hi,
            me,
            mi,
            self.damping,
            self.rank_tol,
            self.preset.band,
            self.preset.tolerance,
            self.regularization == "min-norm",
            self.unconstrained_first,
        )
        if not ok:
            self._failure = str(reason)
            logger.debug(
                "compiled cascade declined (%s): the Python cascade solves the step", reason
            )
            return super()._cascade(data, n)
        self._engine = "compiled"
        self._failure = ""
        self._last_shortcuts = int(n_short)
        return x, time.perf_counter() - t0, list(ranks), int(n_qp), 0


class CompiledClikSolver(ClikSolver):
    """:class:`~dexik.solvers.nullspace.ClikSolver` with the ``pinv``/``augmented`` resolution
    in the compiled core (see the module docstring); the constructor's parameters are the
    parent's."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._compiled = (
            available()
            and self.inverse == "pinv"
            and self.priority == "augmented"
            and self._metric is None
            and not self.decentralized
        )

    def solve(self, levels: Sequence[LevelRows]) -> StepResult:
        if not self._compiled:
            return super().solve(levels)
        t_start = time.perf_counter()
        n = stack_levels(levels)
        prepared, inactive = self._prepare(levels, n)
        if not prepared:
            return super().solve(levels)
        A = prepared[0].A if len(prepared) == 1 else np.concatenate([p.A for p in prepared])
        target = (
            prepared[0].target
            if len(prepared) == 1
            else np.concatenate([p.target for p in prepared])
        )
        m = np.array([p.A.shape[0] for p in prepared], dtype=np.int64)
        alpha = np.array([p.alpha for p in prepared], dtype=np.float64)
        t_built = time.perf_counter()
        y, ranks = _core.clik_augmented(
            np.ascontiguousarray(A, dtype=np.float64),
            np.ascontiguousarray(target, dtype=np.float64),
            m,
            alpha,
            self.rcond,
        )
        if not np.all(np.isfinite(y)):
            raise NumericalError(
                f"CLIK ({self.name}, compiled) produced a velocity with NaN or inf entries "
                f"(inputs were finite): ranks {list(ranks)}"
            )
        t_solved = time.perf_counter()
        reports, relaxed = self._reports(levels, prepared, y)
        return StepResult(
            velocity=y,
            levels=reports,
            status=step_status(reports, levels) if relaxed else "ok",
            method="clik",
            backend=self.name,
            build_time=t_built - t_start,
            solve_time=t_solved - t_built,
            info={
                "inverse": self.inverse,
                "priority": self.priority,
                "decentralized": False,
                "ranks": list(ranks),
                "damping": [0.0] * len(prepared),
                "solved_levels": [lvl.index for lvl in prepared],
                "inactive_tasks": inactive,
                "engine": "compiled",
            },
        )
