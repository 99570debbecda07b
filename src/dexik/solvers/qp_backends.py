"""QP backends of the hierarchical QP: presets, adapters, answer checks and the active-set polish.

Every QP that the cascade of :mod:`dexik.solvers.hqp` builds has the form

.. math::

    \\min_v \\tfrac12 v^T \\operatorname{diag}(h)\\, v + f^T v
    \\quad\\text{s.t.}\\quad lo \\le A v \\le hi ,

with a *diagonal* Hessian ``h >= 0`` (entries may be 0: flat null-space coordinates), entries of
``lo``/``hi`` possibly infinite, and a point ``v_feasible`` known to satisfy the constraints
(:class:`LevelQP`). This module solves such a QP with one backend and returns the primal point and,
when the backend gives them, the signed multipliers ``lam`` of the rows (``lam_i > 0``: row ``i``
at its upper bound, ``lam_i < 0``: at its lower bound, ``0``: inactive), i.e. the KKT conditions
``diag(h) v + f + A^T lam = 0``.

Backends
--------
``"default"``
    DAQP through its native API (``daqp.solve``), no scipy.sparse, no qpsolvers layer.
``"proxqp"``
    ProxSuite's dense ProxQP through its native API (qpsolvers cannot set the infeasibility
    thresholds that ProxQP needs on the cascade's degenerate QPs).
any other name of ``qpsolvers.available_solvers``
    Through ``qpsolvers.solve_problem``; two-sided rows are split into ``G v <= h`` rows, rows
    with ``lo == hi`` become equalities, infinite sides are dropped.

Each backend has a :class:`BackendPreset`: solver settings (natural tolerances and a wall-time
or iteration limit on every call; ``tight`` options for one re-solve when an answer cannot be
certified), ``null_reg`` (a small curvature ``mu`` put on flat coordinates: needed by the
solvers that want a positive definite Hessian, DAQP and quadprog, and used for the iterative
backends too because they fail less often that way), ``band`` (how much the cascade widens a
frozen inequality), ``tolerance`` (used to verify answers and to call a row relaxed), ``polish``
(allow the refinement) and ``retries`` (option sets tried when the backend returns nothing).
``"osqp"`` and ``"piqp"`` are served through their own APIs (``osqp-native``, ``piqp-native``:
two-sided rows as they are). On the random-hierarchy suite of ``tests/solvers/hierarchy_suite.py``
(300 hierarchies, n up to 40, and perturbed copies of each; benchmarks/HIERARCHY_SUITE.md) every
backend reaches the certified lexicographic optimum on at least 99 % with no false success.
Every adapter builds fresh arrays per call (OSQP keeps references to what it is given) and
copies what it returns (ProxQP returns views).

Warm starts across control steps
--------------------------------
The level QPs of consecutive control steps have the same shapes and nearly the same data. With
a :class:`WarmStart` (kept by each :class:`~dexik.solvers.hqp.HqpSolver` whose preset has
``warm_start``: the iterative backends) :func:`solve_level_qp` first tries the level's previous
active set and the one before it (the exact KKT point on each), then at most
:data:`REUSE_ITERATIONS` iterations of the exact active-set method from the previous answer, and accepts it only with the same
certificate as any backend answer; otherwise OSQP, ProxQP and PIQP solve on a persistent
object set up once per level shape and updated with the new data (OSQP keeps its scaling,
``rho`` and last dual iterate; warm starts at the last certified answer made OSQP slower and
ProxQP's single calls take seconds: not used). A level whose persistent call is not certified
loses its object; a level that fails is forgotten.

Certification (exactness whatever the backend)
-----------------------------------------------
An answer is accepted only with a KKT certificate of the *unbiased* problem
(:func:`kkt_certificate`: primal feasible, stationary, multipliers of the right sign on active
rows only). A backend's answer carries it as it is when no ``mu`` biases it; otherwise
:func:`polish_kkt` solves the KKT system on the active set the backend's multipliers name, and
when that is not certified, :func:`refine` (an exact primal active-set method warm-started at
the answer, then cold from the known feasible point) continues until the certificate holds.
A mu-biased answer is never accepted; a level that cannot be certified raises
:class:`SolverError` (the next solver of a fallback chain takes it and the chain reports it).

Never trusting a backend
------------------------
:func:`check_qp_input` rejects NaN/inf in the data (backends report false successes on them:
DAQP returns NaN with success for NaN in ``H``, ProxQP and DAQP ignore a NaN bound).
:func:`check_qp_answer` is the single failure-detection function used by the cascade (and by a
future fallback chain): the answer must exist, be finite, satisfy every row within the preset's
tolerance, and be at least as good as the known feasible point ``v_feasible``.
"""

from __future__ import annotations

import difflib
import logging
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from importlib.util import find_spec
from typing import Any

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numpy.typing import NDArray

from dexik._types import FloatArray
from dexik.exceptions import BackendNotFoundError, NumericalError, SolverError

logger = logging.getLogger(__name__)


#: DAQP treats bounds of magnitude >= 1e30 as infinite.
DAQP_INF = 1e30

#: Backend names served by the native DAQP path (not through qpsolvers).
NATIVE_DEFAULT = "default"


@dataclass(frozen=True)
class BackendPreset:
    """Settings of one backend under which it delivers the cascade's optimum.

    ``solver``: the qpsolvers name, or ``"daqp-native"``; ``options``: keyword settings passed to
    the solver; ``null_reg``: curvature ``mu`` added to flat (zero-Hessian) coordinates, 0 for
    solvers that accept a positive semidefinite Hessian; ``band``: relative widening of frozen
    inequality bounds; ``tolerance``: relative tolerance of the answer checks and of the
    relaxed-row report; ``polish``: remove the ``mu`` bias by the active-set polish;
    ``install``: what to ``pip install``; ``extra``: the dexik extra that provides it
    (``"backends"`` for quadprog, piqp, highspy; empty for the core backends); ``tight``:
    options (merged over ``options``) of one re-solve when an answer cannot be certified;
    ``retries``: option sets (merged over ``options``)
    tried in turn when the backend reports a failure; ``warm_start``: keep a
    :class:`WarmStart` per solver (the previous step's active set tried first, persistent
    persistent backend objects where the backend has them; see :func:`solve_level_qp`).
    """

    name: str
    solver: str
    options: Mapping[str, object] = field(default_factory=dict)
    null_reg: float = 0.0
    band: float = 1e-9
    tolerance: float = 1e-7
    polish: bool = False
    install: str = ""
    retries: tuple[Mapping[str, object], ...] = ()
    extra: str = ""
    tight: Mapping[str, object] = field(default_factory=dict)
    warm_start: bool = False


_DAQP_OPTIONS: dict[str, object] = {
    "primal_tol": 1e-10,
    "dual_tol": 1e-12,
    "iter_limit": 2000,
}

_DAQP_PRESET = BackendPreset(
    NATIVE_DEFAULT,
    "daqp-native",
    _DAQP_OPTIONS,
    null_reg=1e-6,
    band=1e-11,
    tolerance=1e-8,
    polish=True,
    install="daqp",
)

#: Presets of the backends we know (whether installed or not). Measured on random cascades
#: (see ``tests/test_hqp.py``): with these settings each backend matches a tight reference.
PRESETS: dict[str, BackendPreset] = {
    NATIVE_DEFAULT: _DAQP_PRESET,
    # the same settings through qpsolvers instead of DAQP's native API
    "daqp": replace(_DAQP_PRESET, name="daqp", solver="daqp"),
    "quadprog": BackendPreset(
        "quadprog",
        "quadprog",
        {},
        null_reg=1e-8,
        band=1e-11,
        tolerance=1e-8,
        polish=True,
        install="quadprog",
        extra="backends",
    ),
    # The iterative backends solve at their natural tolerances (with a wall-time or iteration
    # limit on every call) and the exact active-set refinement makes their answers exact and
    # certified; ``tight`` is one re-solve when the certificate fails (measured on the
    # random-hierarchy suite, benchmarks/HIERARCHY_SUITE.md)
    "osqp": BackendPreset(
        "osqp",
        "osqp-native",
        {
            "eps_abs": 1e-6,
            "eps_rel": 1e-6,
            # OSQP 1.1 prints "Polishing not needed" to stdout whatever the verbosity: off, the
            # refinement does the polishing
            "polishing": False,
            "max_iter": 20_000,
            "eps_prim_inf": 1e-12,
            "eps_dual_inf": 1e-12,
            "time_limit": 1.0,
        },
        # curvature on flat directions: without it OSQP stalls ("not found") within the first
        # 100 steps of the case study's cascade
        null_reg=1e-6,
        polish=True,
        band=1e-9,
        tolerance=1e-6,
        install="osqp",
        warm_start=True,
        # OSQP 1.1's adaptive rho stalls on some degenerate cascade QPs (dual residual stuck);
        # a fixed rho = 1 solves them, slowly
        retries=({"adaptive_rho": False, "rho": 1.0, "max_iter": 50_000},),
        tight={"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 50_000},
    ),
    # native dense ProxQP: qpsolvers cannot set the infeasibility thresholds, and ProxQP's
    # defaults report degenerate but feasible cascade QPs as primal infeasible; it has no
    # wall-time limit: its iterations are bounded
    "proxqp": BackendPreset(
        "proxqp",
        "proxqp-native",
        {
            "eps_abs": 1e-7,
            "eps_rel": 0.0,
            "eps_primal_inf": 1e-15,
            "eps_dual_inf": 1e-15,
            "max_iter": 1000,
            # inner iterations per outer one (default 1500): single case-study calls took up
            # to 4.3 s with the default, 0.26 s with 100 (2000 steps, cold)
            "max_iter_in": 100,
            "initial_guess": "NO_INITIAL_GUESS",
        },
        null_reg=1e-6,
        band=1e-9,
        tolerance=1e-6,
        polish=True,
        install="proxsuite",
        warm_start=True,
        # at most 1000 iterations on every call, the tight one too (5000 took 0.9 s on a
        # 7-variable level QP of the suite's perturbed copies, and reached the limit anyway)
        tight={"eps_abs": 1e-10, "max_iter": 1000},
    ),
    "clarabel": BackendPreset(
        "clarabel",
        "clarabel",
        {"max_iter": 200, "time_limit": 1.0},
        null_reg=1e-6,
        band=1e-9,
        tolerance=1e-7,
        polish=True,
        install="clarabel",
        warm_start=True,
        tight={"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "max_iter": 500},
    ),
    "piqp": BackendPreset(
        "piqp",
        "piqp-native",
        # no wall-time limit in PIQP: its iterations are bounded
        {"backend": "dense", "max_iter": 250},
        # curvature on flat directions: PIQP reported "not found" on 5 of the suite's first 60
        # hierarchies without it (the refinement removes the bias)
        null_reg=1e-6,
        band=1e-9,
        tolerance=1e-7,
        polish=True,
        install="piqp",
        warm_start=True,
        extra="backends",
        tight={"eps_abs": 1e-11, "eps_rel": 1e-11, "max_iter": 500},
    ),
    "highs": BackendPreset(
        "highs",
        "highs",
        # HiGHS's QP solver ran for minutes on a feasible 50-variable cascade QP: a time limit
        {"output_flag": False, "time_limit": 1.0},
        band=1e-9,
        tolerance=1e-6,
        polish=True,
        install="highspy",
        warm_start=True,
        extra="backends",
        tight={
            "primal_feasibility_tolerance": 1e-11,
            "dual_feasibility_tolerance": 1e-11,
            "optimality_tolerance": 1e-11,
        },
    ),
}

#: Preset for an installed qpsolvers backend that has no entry in :data:`PRESETS`.
_GENERIC = BackendPreset("generic", "", {}, null_reg=1e-8, band=1e-7, tolerance=1e-6, polish=True)


def _qpsolvers_available() -> list[str]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return []
    return sorted(qpsolvers.available_solvers)


def available_backends() -> list[str]:
    """Names accepted by :func:`resolve_backend` on this machine (``"default"`` first)."""
    names: list[str] = []
    if find_spec("daqp") is not None:
        names += [NATIVE_DEFAULT, "daqp-hierarchical"]
    names += _qpsolvers_available()
    return names


def resolve_backend(name: str, options: Mapping[str, object] | None = None) -> BackendPreset:
    """The preset of backend ``name`` (with ``options`` overriding its solver settings).

    Raise :class:`BackendNotFoundError` naming the installed backends, and how to install a
    known but missing one.
    """
    installed = available_backends()
    if name not in installed:
        if name in PRESETS or name == "daqp-hierarchical":
            known = PRESETS.get(name)
            pip = known.install if known is not None else "daqp"
            how = f"`pip install {pip}`"
            if known is not None and known.extra:
                how = f"`pip install 'dexik[{known.extra}]'` (or {how})"
            raise BackendNotFoundError(
                f"QP backend {name!r} is not installed (found: {installed}); install it with {how}"
            )
        missing = sorted(set(PRESETS) - set(installed))
        close = difflib.get_close_matches(name, [*installed, *PRESETS], n=1)
        raise BackendNotFoundError(
            f"unknown QP backend {name!r}"
            + (f" (did you mean {close[0]!r}?)" if close else "")
            + f"; installed backends: {installed}"
            + (f"; known to dexik but not installed: {missing}" if missing else "")
            + " (any qpsolvers backend works once installed, e.g. `pip install osqp`)"
        )
    if name == "daqp-hierarchical":
        preset = BackendPreset(name, "daqp-hierarchical", {}, tolerance=1e-6, install="daqp")
    elif name in PRESETS:
        preset = PRESETS[name]
    else:  # an installed qpsolvers backend without a preset of ours
        preset = replace(_GENERIC, name=name, solver=name, install=name)
    if options:
        preset = replace(preset, options={**preset.options, **options})
    return preset


@dataclass
class LevelQP:
    """``min 1/2 v^T diag(h) v + f^T v  s.t.  lo <= A v <= hi`` (see the module docstring).

    ``h_true``: the Hessian diagonal of the problem one actually wants (``h`` may add ``mu`` on
    flat coordinates); ``v_feasible``: a point satisfying the constraints; ``label``: names the
    level in error messages.
    """

    h: FloatArray
    f: FloatArray
    A: FloatArray
    lo: FloatArray
    hi: FloatArray
    v_feasible: FloatArray
    label: str
    h_true: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(self.f.shape[0])

    def objective(self, v: FloatArray) -> float:
        """Objective of the unbiased problem (``h_true``) at ``v``."""
        h = self.h if self.h_true is None else self.h_true
        return float(0.5 * np.dot(h * v, v) + np.dot(self.f, v))


@dataclass
class QPAnswer:
    """What a backend returned: primal ``v``, signed row multipliers ``lam`` (or None)."""

    v: FloatArray | None
    lam: FloatArray | None
    status: str
    solve_time: float
    polished: bool = False
    certified: bool = False
    reused: bool = False  # certified on the previous call's active set, no backend call


@dataclass
class LevelMemory:
    """What :func:`solve_level_qp` keeps of one level QP between calls (see :class:`WarmStart`).

    ``shape``: ``(n, m)`` of the (row-normalized) QP it was built for; ``v``, ``lam``: the last
    certified answer; ``side``: its active set (``+1`` row held at its upper bound, ``-1`` at its
    lower bound, ``0`` inactive); ``solver``: a persistent backend object set up for ``shape``
    (None: build one at the next call)."""

    shape: tuple[int, int]
    v: FloatArray | None = None
    lam: FloatArray | None = None
    side: NDArray[np.int8] | None = None
    solver: Any = None
    #: the active set before ``side`` (the last different one): an optimum that alternates
    #: between two active sets from one step to the next is certified on one of them
    other_side: NDArray[np.int8] | None = None

    def remember(self, qp: LevelQP, v: FloatArray, lam: FloatArray | None) -> None:
        """Keep the certified answer ``(v, lam)`` of ``qp`` and its active set: the rows whose
        multiplier is clearly nonzero (``|lam_i| > 1e-9 max(1, ||lam||)``) and that sit at the
        bound its sign names (within ``1e-7 (1 + |bound|)``, as :func:`kkt_certificate`)."""
        self.v = v.copy()
        if lam is None or lam.shape != (qp.A.shape[0],):
            self.lam, self.side = None, None
            return
        self.lam = lam.copy()
        scale = max(1.0, float(np.abs(lam).max(initial=0.0)))
        Av = qp.A @ v
        with np.errstate(invalid="ignore"):
            at_hi = np.abs(Av - qp.hi) <= 1e-7 * (1.0 + np.abs(qp.hi))
            at_lo = np.abs(Av - qp.lo) <= 1e-7 * (1.0 + np.abs(qp.lo))
        side = np.zeros(lam.shape[0], dtype=np.int8)
        side[(lam > 1e-9 * scale) & at_hi] = 1
        side[(lam < -1e-9 * scale) & at_lo] = -1
        if self.side is not None and not np.array_equal(self.side, side):
            self.other_side = self.side
        self.side = side


class WarmStart:
    """State carried between the calls of :func:`solve_level_qp` for the level QPs of
    consecutive control steps (one per :class:`~dexik.solvers.hqp.HqpSolver`).

    The level QPs of consecutive steps have the same shape and nearly the same data, so their
    optimal active sets are mostly the same. Per level (keyed by its label; a new entry when
    the shape ``(n, m)`` changes) it keeps a :class:`LevelMemory`. Nothing in it can make an
    answer accepted: every answer still needs the KKT certificate of the QP at hand; a level
    that fails (not certified, or the backend raised) is forgotten, so the next call starts
    cold. ``stats`` counts the calls certified on the previous active set (``reused``), the
    backend calls on a persistent object (``persistent``) and the objects set up (``setups``).
    ``reuse_active_set=False`` keeps only the persistent backend objects (every level
    QP then goes to its backend).
    """

    def __init__(self, reuse_active_set: bool = True) -> None:
        self.reuse_active_set = reuse_active_set
        self._levels: dict[str, LevelMemory] = {}
        self.stats: dict[str, int] = {"reused": 0, "persistent": 0, "setups": 0, "resets": 0}

    def memory(self, qp: LevelQP) -> LevelMemory:
        """The memory of ``qp``'s level, new (empty) if its shape changed."""
        shape = (qp.n, int(qp.A.shape[0]))
        mem = self._levels.get(qp.label)
        if mem is None or mem.shape != shape:
            mem = self._levels[qp.label] = LevelMemory(shape)
        return mem

    def forget(self, qp: LevelQP) -> None:
        """Drop everything kept about ``qp``'s level (after a failure)."""
        if self._levels.pop(qp.label, None) is not None:
            self.stats["resets"] += 1

    def clear(self) -> None:
        self._levels.clear()

    def __reduce__(self) -> tuple[type[WarmStart], tuple[bool]]:
        # backend objects do not pickle (nor deep-copy): a copy starts empty, which is always
        # safe (the state only makes answers cheaper)
        return (WarmStart, (self.reuse_active_set,))


def check_qp_input(qp: LevelQP) -> None:
    """Raise :class:`NumericalError` if the QP data hold NaN/inf (bounds may be +-inf)."""
    if not (np.isfinite(qp.A).all() and np.isfinite(qp.f).all() and np.isfinite(qp.h).all()):
        for label, arr in (("Hessian", qp.h), ("linear term", qp.f), ("constraint matrix", qp.A)):
            if not np.isfinite(arr).all():
                raise NumericalError(f"{qp.label}: QP {label} has NaN or inf entries")
    if not (qp.lo <= qp.hi).all():  # also False for NaN
        if np.isnan(qp.lo).any() or np.isnan(qp.hi).any():
            raise NumericalError(f"{qp.label}: QP bounds have NaN entries")
        raise NumericalError(f"{qp.label}: QP has lower bounds above upper bounds")


def normalized_rows(qp: LevelQP) -> LevelQP:
    """The same QP with every constraint row (and its bounds) scaled to unit norm.

    Mathematically a no-op (multipliers scale by the row norms); numerically it keeps rows that
    barely depend on the remaining freedom from dominating the backends' scaling, and makes the
    answer checks' tolerances distances in ``v``. Rows of zero norm are dropped.
    """
    if qp.A.shape[0] == 0:
        return qp
    norms = np.sqrt(np.einsum("ij,ij->i", qp.A, qp.A))
    A, lo, hi = qp.A, qp.lo, qp.hi
    if not (norms > 0.0).all():
        keep = norms > 0.0
        A, lo, hi, norms = A[keep], lo[keep], hi[keep], norms[keep]
    inv = 1.0 / norms
    return LevelQP(
        qp.h, qp.f, A * inv[:, None], lo * inv, hi * inv, qp.v_feasible, qp.label, qp.h_true
    )


def _row_slack_tol(qp: LevelQP, tol: float) -> FloatArray:
    # an infinite side is never violated, so the smaller magnitude is the finite bound's scale
    return tol * (1.0 + np.minimum(np.abs(qp.lo), np.abs(qp.hi)))


def check_qp_answer(qp: LevelQP, v: FloatArray | None, *, tol: float) -> str | None:
    """Return ``None`` if ``v`` is an acceptable answer of ``qp``, else the reason it is not.

    This is the one failure-detection function of the cascade (and of a fallback chain). It
    checks, whatever the backend said: ``v`` exists, has the right shape, is finite; every row
    satisfies ``lo - tol_i <= A v <= hi + tol_i`` with ``tol_i = tol (1 + |bound_i|)``; and the
    (unbiased) objective is not worse than at ``qp.v_feasible`` (a feasible point known to the
    cascade) by more than ``tol (1 + |objective|)``.
    """
    if v is None:
        return "no solution returned"
    if v.shape != (qp.n,):
        return f"solution has shape {v.shape}, expected ({qp.n},)"
    if not np.isfinite(v).all():
        return "solution has NaN or inf entries"
    if qp.A.shape[0]:
        Av = qp.A @ v
        excess = np.maximum(qp.lo - Av, Av - qp.hi) - _row_slack_tol(qp, tol)
        worst = float(excess.max())
        if worst > 0.0:
            return f"constraints violated by {worst:.3g} beyond tolerance"
    ref = qp.objective(qp.v_feasible)
    obj = qp.objective(v)
    if obj > ref + tol * (1.0 + abs(ref)):
        return f"objective {obj:.6g} worse than at a known feasible point ({ref:.6g})"
    return None


def polish(qp: LevelQP, answer: QPAnswer) -> FloatArray | None:
    """:func:`polish_kkt` without the multipliers."""
    out = polish_kkt(qp, answer)
    return None if out is None else out[0]


def polish_kkt(qp: LevelQP, answer: QPAnswer) -> tuple[FloatArray, FloatArray] | None:
    """Exact optimum of ``qp`` (with ``h_true``) on the active set of ``answer``, if certified.

    Active rows ``a`` (``lam != 0``) are held at the bound their multiplier's sign names. With
    ``P`` the coordinates of positive curvature and ``F`` the flat ones, the KKT conditions
    ``h_P v_P + f_P + A_aP^T l = 0``, ``f_F + A_aF^T l = 0``, ``A_a v = b_a`` reduce to

    .. math::

        \\begin{bmatrix} A_{aP} H_P^{-1} A_{aP}^T & -A_{aF} \\\\ A_{aF}^T & 0 \\end{bmatrix}
        \\begin{bmatrix} l \\\\ v_F \\end{bmatrix}
        = \\begin{bmatrix} -b_a - A_{aP} H_P^{-1} f_P \\\\ -f_F \\end{bmatrix},
        \\qquad v_P = -H_P^{-1}(f_P + A_{aP}^T l),

    solved by minimum-norm least squares (degenerate active sets allowed). The result
    ``(v, lam)`` (``lam`` the signed multipliers of all rows, 0 off the active set) is returned
    only if it solves that system and its multipliers have the right signs (the caller then
    checks it with :func:`kkt_certificate`); otherwise ``None``.
    """
    if answer.v is None or answer.lam is None:
        return None
    lam0 = answer.lam
    abs_lam = np.abs(lam0)
    lam_scale = max(1.0, float(abs_lam.max())) if lam0.size else 1.0
    # active: a multiplier clearly nonzero and the row at the bound it names (first-order
    # backends leave small multipliers on inactive rows; active-set backends give exact zeros)
    Av = qp.A @ answer.v
    upper_all = lam0 > 0
    bound = np.where(upper_all, qp.hi, qp.lo)
    act = (abs_lam > 1e-9 * lam_scale) & (np.abs(Av - bound) <= 1e-6 * (1.0 + np.abs(Av)))
    return kkt_on_active_set(qp, act, upper_all, bound)


def kkt_on_active_set(
    qp: LevelQP,
    act: NDArray[np.bool_],
    upper_all: NDArray[np.bool_],
    bound: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray] | None:
    """The KKT point of ``qp`` (``h_true``) with the rows ``act`` held at their upper bound
    where ``upper_all``, else at their lower bound (the system of :func:`polish_kkt`);
    ``(v, lam)`` or None if that system is inconsistent or a multiplier has the wrong sign.
    Not certified: the caller checks the point with :func:`kkt_certificate`."""
    h = qp.h if qp.h_true is None else qp.h_true
    if bound is None:
        bound = np.where(upper_all, qp.hi, qp.lo)
    b_act = bound[act]
    if not np.isfinite(b_act).all():
        return None
    upper = upper_all[act]
    Aa = qp.A[act]
    pos = h > 0.0
    all_pos = bool(pos.all())
    if all_pos:
        hP, fP, AaP = h, qp.f, Aa
        fF = np.zeros(0)
        AaF = np.zeros((Aa.shape[0], 0))
    else:
        hP, fP, AaP = h[pos], qp.f[pos], Aa[:, pos]
        fF, AaF = qp.f[~pos], Aa[:, ~pos]
    na, nf = AaF.shape
    AaP_over_h = AaP / hP
    v = np.empty(qp.n)
    if na + nf == 0:
        lam_a = np.zeros(0)
        v[:] = -fP / hP
    else:
        K = np.zeros((na + nf, na + nf))
        K[:na, :na] = AaP_over_h @ AaP.T
        if nf:
            K[:na, na:] = -AaF
            K[na:, :na] = AaF.T
        rhs = np.empty(na + nf)
        rhs[:na] = -b_act - AaP_over_h @ fP
        rhs[na:] = -fF
        sol = _min_norm_solve(K, rhs)
        if sol is None or np.abs(K @ sol - rhs).max() > 1e-9 * (1.0 + np.abs(rhs).max()):
            return None
        lam_a = sol[:na]
        vP = -(fP + AaP.T @ lam_a) / hP
        if all_pos:
            v[:] = vP
        else:
            v[pos] = vP
            v[~pos] = sol[na:]
    if na:
        # multipliers must have the sign of the bound they hold (equality-like rows: any sign)
        lam_tol = 1e-9 * max(1.0, float(np.abs(lam_a).max()))
        wrong = np.where(upper, lam_a < -lam_tol, lam_a > lam_tol)
        if wrong.any() and (wrong & (qp.hi[act] > qp.lo[act])).any():
            return None
    lam_full = np.zeros(qp.A.shape[0])
    lam_full[act] = lam_a
    return v, lam_full


def kkt_certificate(
    qp: LevelQP, v: FloatArray, lam: FloatArray, *, tol: float = 1e-9, primal_tol: float = 1e-9
) -> str | None:
    """``None`` if ``(v, lam)`` satisfies the KKT conditions of ``qp`` (unbiased: ``h_true``),
    else what fails. Rows are taken to be of unit norm (:func:`normalized_rows`).

    With ``g = h v + f`` and ``s = max(1, ||g||_inf, ||lam||_inf)``:

    - primal feasibility: ``lo - e (1 + |lo|) <= A v <= hi + e (1 + |hi|)``, ``e = primal_tol``
      (the rows held on a nearly dependent active set are met to round-off of its condition);
    - stationarity: ``||h v + f + A^T lam||_inf <= tol s`` (the paper's KKT conditions of one
      level, with the signed multipliers of the module docstring);
    - dual sign and complementarity: ``lam_i > tol s`` only at the upper bound, ``lam_i < -tol s``
      only at the lower bound (within ``1e-7 (1 + |bound|)``: a row ``1e-7`` from its bound
      with a multiplier there is a certificate of a neighbouring point only, refused).
    """
    h = qp.h if qp.h_true is None else qp.h_true
    if v.shape != (qp.n,) or lam.shape != (qp.A.shape[0],):
        return "certificate: wrong shapes"
    if not (np.isfinite(v).all() and np.isfinite(lam).all()):
        return "certificate: NaN or inf"
    g = h * v + qp.f
    scale = max(1.0, float(np.abs(g).max(initial=0.0)), float(np.abs(lam).max(initial=0.0)))
    if qp.A.shape[0]:
        Av = qp.A @ v
        with np.errstate(invalid="ignore"):
            over = np.maximum(
                qp.lo - primal_tol * (1.0 + np.abs(qp.lo)) - Av,
                Av - qp.hi - primal_tol * (1.0 + np.abs(qp.hi)),
            )
        if float(np.nanmax(over, initial=-1.0)) > 0.0:
            return f"certificate: rows violated by {float(np.nanmax(over)):.3g}"
        g = g + qp.A.T @ lam
        at_hi = np.abs(Av - qp.hi) <= 1e-7 * (1.0 + np.abs(qp.hi))
        at_lo = np.abs(Av - qp.lo) <= 1e-7 * (1.0 + np.abs(qp.lo))
        if ((lam > tol * scale) & ~at_hi).any() or ((lam < -tol * scale) & ~at_lo).any():
            return "certificate: a multiplier of the wrong sign or on an inactive row"
    res = float(np.abs(g).max(initial=0.0))
    if res > tol * scale:
        return f"certificate: stationarity residual {res:.3g}"
    return None


def _eqp(
    h: FloatArray,
    f: FloatArray,
    Aw: FloatArray,
    bw: FloatArray,
    x: FloatArray,
    *,
    direction: bool = False,
) -> tuple[FloatArray, FloatArray] | None:
    """Minimizer of ``1/2 v^T diag(h) v + f^T v`` on ``Aw v = bw`` nearest ``x`` and its
    multipliers ``lam`` (``h v + f + Aw^T lam = 0``), or None if inconsistent.

    Written ``v = x + p``: with ``P`` the coordinates of positive curvature and ``F`` the flat
    ones, ``p_P = -(g_P + A_P^T lam) / h_P`` (``g = h x + f``) and ``[lam; p_F]`` solve the
    reduced system of :func:`polish` by minimum-norm least squares (flat coordinates and
    dependent rows move as little as possible). With ``direction``, an inaccurate solution of a
    nearly singular system (a held row coupled to flat coordinates by entries of 1e-8: the
    minimizer lies far away) is returned too, as a direction for the ratio test."""
    g = h * x + f
    r = bw - Aw @ x
    pos = h > 0.0
    hP, gP, AP = h[pos], g[pos], Aw[:, pos]
    gF, AF = g[~pos], Aw[:, ~pos]
    na, nf = AF.shape
    p = np.zeros(h.shape[0])
    if na + nf == 0:
        p[pos] = -gP / hP
        return x + p, np.zeros(0)
    AP_h = AP / hP
    K = np.zeros((na + nf, na + nf))
    K[:na, :na] = AP_h @ AP.T
    K[:na, na:] = -AF
    K[na:, :na] = AF.T
    rhs = np.concatenate([-r - AP_h @ gP, -gF])
    sol = _min_norm_solve(K, rhs)
    bound = 1e-10 * (1.0 + np.abs(rhs).max())
    if sol is not None and np.abs(K @ sol - rhs).max() > 1e-3 * bound:
        # one step of iterative refinement (ill-conditioned K: nearly dependent held rows)
        corr = _min_norm_solve(K, rhs - K @ sol)
        if corr is not None:
            sol = sol + corr
    if sol is None or np.abs(K @ sol - rhs).max() > bound:
        # nearly singular K (a held row that depends on flat coordinates through entries of
        # 1e-7): the SVD solution keeps singular values down to round-off; the step it gives
        # may be long, and the ratio test of refine() cuts it at the first blocking row
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        if not np.isfinite(sol).all():
            return None
        if np.abs(K @ sol - rhs).max() > bound and not direction:
            return None
    lam = sol[:na]
    p[pos] = -(gP + AP.T @ lam) / hP
    p[~pos] = sol[na:]
    return x + p, lam


def refine(
    qp: LevelQP, v: FloatArray | None, lam: FloatArray | None, *, max_iter: int | None = None
) -> tuple[FloatArray, FloatArray] | None:
    """The exact optimum of ``qp`` (unbiased, rows of unit norm) by a primal active-set method
    warm-started at a backend's answer ``(v, lam)``; ``(v*, lam*)`` or None.

    Start: the point of the segment from the known feasible ``qp.v_feasible`` to ``v`` that is
    farthest along it and feasible (exactly: a ratio test), and the working set ``W`` of rows the
    backend's multipliers name (each at the bound its sign names) plus the rows with
    ``lo == hi``. Iteration: ``v_W`` = the minimizer on ``A_W v = b_W`` (:func:`_eqp`); move
    toward it until a row outside ``W`` blocks (it joins ``W``); at ``v_W`` itself, drop the row
    of ``W`` whose multiplier has the most wrong sign, or stop when none has: then every KKT
    condition holds with exact arithmetic up to round-off, and :func:`kkt_certificate` decides.
    The rows already in ``W`` stay feasible on the way (``a_i v`` moves monotonically to its
    bound); when a row blocks, the rows of ``W`` not yet at their bound leave it (they were
    the backend's guesses), so that ``W`` holds only rows met with equality and stays
    consistent (repeated rows at different bounds). At most ``max_iter`` (default ``2 m + 10``) iterations."""
    h = qp.h if qp.h_true is None else qp.h_true
    A, lo, hi = qp.A, qp.lo, qp.hi
    m = A.shape[0]
    x = qp.v_feasible.astype(float, copy=True)
    eq = np.isfinite(lo) & (lo == hi)
    side = np.zeros(m, dtype=np.int8)  # +1: held at hi, -1: held at lo, 0: free
    side[eq] = 1
    Ax = A @ x if m else np.zeros(0)
    if m and v is not None and np.isfinite(v).all():
        d = v - x
        Ad = A @ d
        t = 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            up = np.where(Ad > 0.0, (hi - Ax) / Ad, np.inf)
            dn = np.where(Ad < 0.0, (lo - Ax) / Ad, np.inf)
        t = float(min(1.0, np.nanmin(np.minimum(up, dn), initial=1.0)))
        t = max(t, 0.0)
        x = x + t * d
        Ax = A @ x
    elif v is not None and np.isfinite(v).all():
        x = v.astype(float, copy=True)
    if m and lam is not None and lam.shape == (m,) and np.isfinite(lam).all():
        lam_scale = max(1.0, float(np.abs(lam).max()))
        named = np.abs(lam) > 1e-9 * lam_scale
        if v is not None and np.isfinite(v).all():
            # and near the bound it names (interior-point and first-order backends leave
            # small multipliers on inactive rows)
            Av = A @ v
            named &= np.where(lam > 0, np.abs(Av - hi), np.abs(Av - lo)) <= 1e-6 * (
                1.0 + np.abs(Av)
            )
        side[named & (lam > 0) & np.isfinite(hi)] = 1
        side[named & (lam < 0) & np.isfinite(lo)] = -1
        side[eq] = 1
    # rows of W that are the backend's guesses, not yet reached (they leave W when a row blocks)
    tentative = side != 0
    tentative[eq] = False
    limit = 2 * m + 10 if max_iter is None else max_iter
    push: tuple[int, float] | None = None
    restarted = False
    for _ in range(limit):
        W = np.flatnonzero(side)
        bw = np.where(side[W] > 0, hi[W], lo[W])
        if push is not None:
            # the step after a drop: toward the minimizer with the dropped row moved off its
            # bound (into the feasible side), so that the step leaves the bound (with flat
            # coordinates the nearest minimizer on W alone may point back across it)
            r_push, b_push = push
            push = None
            moved = _eqp(h, qp.f, A[np.append(W, r_push)], np.append(bw, b_push), x)
            if moved is not None:
                p = moved[0] - x
                Ap = A @ p
                free = side == 0
                free[r_push] = False
                with np.errstate(divide="ignore", invalid="ignore"):
                    up = np.where(free & (Ap > 1e-14), (hi - Ax) / Ap, np.inf)
                    dn = np.where(free & (Ap < -1e-14), (lo - Ax) / Ap, np.inf)
                steps = np.minimum(up, dn)
                j = int(np.argmin(steps))
                t = min(1.0, float(steps[j]))
                x = x + max(t, 0.0) * p
                Ax = A @ x
                if t < 1.0:
                    side[j] = 1 if up[j] <= dn[j] else -1
                continue
        target = _eqp(h, qp.f, A[W], bw, x)
        if target is None and not tentative.any():
            # a far minimizer: step along the SVD solution if a row blocks the way
            far = _eqp(h, qp.f, A[W], bw, x, direction=True)
            if far is not None and m:
                p = far[0] - x
                Ap = A @ p
                free = side == 0
                with np.errstate(divide="ignore", invalid="ignore"):
                    up = np.where(free & (Ap > 1e-14), (hi - Ax) / Ap, np.inf)
                    dn = np.where(free & (Ap < -1e-14), (lo - Ax) / Ap, np.inf)
                steps = np.minimum(up, dn)
                j = int(np.argmin(steps))
                if float(steps[j]) < 1.0:
                    x = x + max(float(steps[j]), 0.0) * p
                    Ax = A @ x
                    side[j] = 1 if up[j] <= dn[j] else -1
                    continue
        if target is None:
            if not tentative.any():
                if restarted or not (side[~eq] != 0).any():
                    return None
                # once: restart from x with only the rows lo == hi held (x is feasible)
                restarted = True
                side[~eq] = 0
                continue
            # the backend's guesses are inconsistent (repeated rows at different bounds): keep
            # the rows held at x
            held = np.abs(Ax[W] - bw) <= 1e-9 * (1.0 + np.abs(bw))
            side[W[~held & tentative[W]]] = 0
            tentative[:] = False
            continue
        vw, lam_w = target
        p = vw - x
        if m:
            Ap = A @ p
            free = side == 0
            with np.errstate(divide="ignore", invalid="ignore"):
                up = np.where(free & (Ap > 1e-14), (hi - Ax) / Ap, np.inf)
                dn = np.where(free & (Ap < -1e-14), (lo - Ax) / Ap, np.inf)
            steps = np.minimum(up, dn)
            j = int(np.argmin(steps))
            t = float(steps[j])
        else:
            t = np.inf
        if t < 1.0:
            x = x + max(t, 0.0) * p
            Ax = A @ x
            # the rows of W not yet at their bound were targets (from the backend's
            # multipliers): keep only those held at x, so that W stays consistent
            if tentative.any():
                held = np.abs(Ax[W] - bw) <= 1e-9 * (1.0 + np.abs(bw))
                side[W[~held & tentative[W]]] = 0
                tentative[:] = False
            side[j] = 1 if up[j] <= dn[j] else -1
            continue
        x = vw
        Ax = A @ x if m else Ax
        lam_full = np.zeros(m)
        lam_full[W] = lam_w
        # the signed multipliers: held at hi must be >= 0, at lo <= 0; rows lo == hi: any
        wrong = np.where(side[W] > 0, -lam_w, lam_w)
        wrong[eq[W]] = -np.inf
        if W.size == 0 or float(wrong.max()) <= 1e-10 * max(1.0, float(np.abs(lam_w).max())):
            return x, lam_full
        r_drop = int(W[int(np.argmax(wrong))])
        side[r_drop] = 0
        b_r = hi[r_drop] if Ax[r_drop] >= 0.5 * (lo[r_drop] + hi[r_drop]) else lo[r_drop]
        width = hi[r_drop] - lo[r_drop]
        delta = min(1e-3 * (1.0 + abs(b_r)), 0.5 * width)
        push = (r_drop, b_r - delta if b_r == hi[r_drop] else b_r + delta)
    return None


_GELSY_LWORK: dict[int, int] = {}


def _min_norm_solve(K: FloatArray, rhs: FloatArray) -> FloatArray | None:
    """Minimum-norm least-squares solution of the square system ``K x = rhs`` (or None).

    LAPACK ``gelsy`` (complete orthogonal factorization, rank cutoff 1e-13) called directly:
    the same answer as ``scipy.linalg.lstsq(..., lapack_driver="gelsy")`` at a quarter of the
    call overhead on the small systems of the polish.
    """
    k = K.shape[0]
    gelsy = scipy.linalg.lapack.dgelsy
    lwork = _GELSY_LWORK.get(k)
    if lwork is None:
        work, info = scipy.linalg.lapack.dgelsy_lwork(k, k, 1, 1e-13)
        lwork = max(int(work), 1) if info == 0 else 4 * k + 64
        _GELSY_LWORK[k] = lwork
    _, x, _, _, info = gelsy(K, rhs, np.zeros(k, dtype=np.int32), 1e-13, lwork)
    if info != 0 or not np.isfinite(x).all():
        return None
    return np.asarray(x, dtype=float)


# --------------------------------------------------------------------------------------------
# adapters


def _solve_daqp_native(qp: LevelQP, preset: BackendPreset) -> QPAnswer:
    import daqp

    m = qp.A.shape[0]
    H = np.diag(qp.h)
    A = np.ascontiguousarray(qp.A) if m else np.zeros((0, qp.n))
    bu = np.minimum(qp.hi, DAQP_INF)
    bl = np.maximum(qp.lo, -DAQP_INF)
    sense = np.zeros(m, dtype=np.intc)
    t0 = time.perf_counter()
    try:
        x, _fval, exitflag, info = daqp.solve(H, qp.f.copy(), A, bu, bl, sense, **preset.options)
    except Exception as exc:  # a backend's own exception, wrapped
        raise SolverError(f"backend {preset.name!r} raised at {qp.label}: {exc}") from exc
    dt = time.perf_counter() - t0
    if exitflag < 1:
        return QPAnswer(None, None, f"daqp exit flag {exitflag}", dt)
    lam = np.array(info["lam"], dtype=float, copy=True)
    return QPAnswer(np.array(x, dtype=float, copy=True), lam, "optimal", dt)


def _retry_afresh(
    solve: Callable[[LevelQP, BackendPreset, LevelMemory | None], QPAnswer],
    qp: LevelQP,
    preset: BackendPreset,
    memory: LevelMemory | None,
    exc: Exception,
) -> QPAnswer:
    """After a native backend call raised ``exc``: a persistent solver object is dropped and
    the call made once more on a fresh one; a fresh call that raised is a SolverError."""
    if memory is not None:
        persisted = memory.solver is not None
        memory.solver = None
        if persisted:
            logger.debug("%s: persistent %s object raised (%s): afresh", qp.label, preset.name, exc)
            return solve(qp, preset, memory)
    raise SolverError(f"backend {preset.name!r} raised at {qp.label}: {exc}") from exc


def _solve_proxqp_native(
    qp: LevelQP, preset: BackendPreset, memory: LevelMemory | None = None
) -> QPAnswer:
    """Dense ProxQP through its own API. With a ``memory``, the model is initialized once per
    shape and later calls ``update`` its data (with the preconditioner recomputed: a level's
    data may change a lot between unrelated problems); without one, a fresh model each call.
    Either way it starts as the preset says (no initial guess): warm-started at the level's
    last certified answer (``InitialGuess.WARM_START``, ``z`` its multipliers), single calls on
    the case study's level 3 took up to 7.7 s (2000 steps; 0.5 s cold)."""
    from proxsuite import proxqp

    m = qp.A.shape[0]
    model = memory.solver if memory is not None else None
    t0 = time.perf_counter()
    try:
        if model is not None:
            model.update(
                H=np.diag(qp.h),
                g=qp.f.copy(),
                C=qp.A.copy() if m else None,
                l=qp.lo.copy() if m else None,
                u=qp.hi.copy() if m else None,
                update_preconditioner=True,
            )
        else:
            model = proxqp.dense.QP(qp.n, 0, m)
            for key, value in preset.options.items():
                if key == "initial_guess" and isinstance(value, str):
                    value = getattr(proxqp.InitialGuess, value)
                setattr(model.settings, key, value)
            model.settings.verbose = False
            model.init(
                np.diag(qp.h),
                qp.f.copy(),
                None,
                None,
                qp.A.copy() if m else None,
                qp.lo.copy() if m else None,
                qp.hi.copy() if m else None,
            )
            if memory is not None:
                memory.solver = model
        model.solve()
    except Exception as exc:
        return _retry_afresh(_solve_proxqp_native, qp, preset, memory, exc)
    dt = time.perf_counter() - t0
    status = model.results.info.status
    # without success (iteration limit, or a false infeasibility on a thin feasible set: the
    # cascade's QPs are feasible by construction) the point is kept as an inexact answer, for
    # the refinement to make exact or for solve_level_qp to refuse, like an inexact qpsolvers one
    label = "optimal" if status == proxqp.QPSolverOutput.PROXQP_SOLVED else f"inexact ({status})"
    # results.x / results.z are views overwritten by the next solve: copy them
    x = np.array(model.results.x, dtype=float, copy=True)
    lam = np.array(model.results.z, dtype=float, copy=True) if m else np.zeros(0)
    if not np.all(np.isfinite(x)):
        return QPAnswer(None, None, str(status), dt)
    return QPAnswer(x, lam if np.all(np.isfinite(lam)) else None, label, dt)


def _solve_piqp_native(
    qp: LevelQP, preset: BackendPreset, memory: LevelMemory | None = None
) -> QPAnswer:
    """PIQP's dense solver through its own API: two-sided rows as they are
    (``h_l <= G x <= h_u``, infinite sides allowed), the signed multipliers ``z_u - z_l``.
    With a ``memory`` the solver is set up once per shape and later calls ``update`` its data
    (PIQP is an interior-point method: no warm start of the iterates)."""
    import piqp

    m = qp.A.shape[0]
    solver = memory.solver if memory is not None else None
    P = np.asfortranarray(np.diag(qp.h))
    G = np.asfortranarray(qp.A) if m else None
    lo = qp.lo.copy() if m else None
    hi = qp.hi.copy() if m else None
    t0 = time.perf_counter()
    try:
        if solver is not None:
            solver.update(P=P, c=qp.f.copy(), G=G, h_l=lo, h_u=hi)
        else:
            solver = piqp.DenseSolver()
            solver.settings.verbose = False
            for key, value in preset.options.items():
                if key != "backend":
                    setattr(solver.settings, key, value)
            solver.setup(P, qp.f.copy(), None, None, G, lo, hi)
            if memory is not None:
                memory.solver = solver
        status = solver.solve()
    except Exception as exc:
        return _retry_afresh(_solve_piqp_native, qp, preset, memory, exc)
    dt = time.perf_counter() - t0
    res = solver.result
    x = np.array(res.x, dtype=float, copy=True)
    if x.shape != (qp.n,) or not np.isfinite(x).all():
        return QPAnswer(None, None, str(status), dt)
    label = "optimal" if status == piqp.PIQP_SOLVED else f"inexact ({status})"
    lam = np.array(res.z_u, dtype=float) - np.array(res.z_l, dtype=float) if m else np.zeros(0)
    return QPAnswer(x, lam if np.isfinite(lam).all() else None, label, dt)


def _solve_osqp_native(
    qp: LevelQP, preset: BackendPreset, memory: LevelMemory | None = None
) -> QPAnswer:
    """OSQP through its own API: two-sided rows as they are (OSQP's ``l <= A x <= u``, its ``y``
    the signed multipliers of this module), the builtin algebra named (OSQP's default probes
    for the CUDA and MKL extensions by import on every setup: 0.7 ms of the call). ``A`` is
    passed dense (every entry stored, zeros included), so its sparsity depends only on the
    shape: with a ``memory`` the solver object is set up once per shape and later calls only
    ``update`` ``q, l, u, Px, Ax`` (OSQP keeps its scaling, its adapted ``rho`` and its last
    dual iterate); without one, a fresh object. Either way ``x`` starts at the known feasible
    point. OSQP keeps references to what it is given: fresh arrays."""
    import osqp

    m, n = qp.A.shape
    Px = qp.h.astype(float)  # a fresh copy
    Ax = np.ascontiguousarray(qp.A.T).ravel() if m else np.zeros(0)  # column-major: CSC data
    t0 = time.perf_counter()
    solver = memory.solver if memory is not None else None
    try:
        if solver is not None:
            solver.update(q=qp.f.copy(), l=qp.lo.copy(), u=qp.hi.copy(), Px=Px, Ax=Ax)
        else:
            import scipy.sparse as sp

            # CSC built directly (scipy's constructors cost more than the solve on these sizes)
            P = sp.csc_matrix(
                (Px, np.arange(n, dtype=np.int32), np.arange(n + 1, dtype=np.int32)),
                shape=(n, n),
            )
            A = sp.csc_matrix(
                (
                    Ax,
                    np.tile(np.arange(m, dtype=np.int32), n),
                    np.arange(0, m * n + 1, max(m, 1), dtype=np.int32)[: n + 1]
                    if m
                    else np.zeros(n + 1, dtype=np.int32),
                ),
                shape=(m, n),
            )
            solver = osqp.OSQP(algebra="builtin")
            settings: dict[str, Any] = {"verbose": False, **preset.options}
            solver.setup(P, qp.f.copy(), A, qp.lo.copy(), qp.hi.copy(), **settings)
            if memory is not None:
                memory.solver = solver
        # x at the known feasible point; y, on a persistent object, OSQP's own from its last
        # solve of this level (at the level's last certified answer and its multipliers, the
        # step took 8.6-8.7 D instead of 7.8-8.1 D in --warm persistent: OSQP solves the
        # mu-biased problem, the certified answer is the unbiased one's)
        solver.warm_start(x=qp.v_feasible.copy())
        res = solver.solve(raise_error=False)
    except Exception as exc:
        return _retry_afresh(_solve_osqp_native, qp, preset, memory, exc)
    dt = time.perf_counter() - t0
    x = np.array(res.x, dtype=float, copy=True)
    if x.shape != (qp.n,) or not np.isfinite(x).all():
        return QPAnswer(None, None, str(res.info.status), dt)
    # without success (iteration or time limit) the point is kept as an inexact answer: it is
    # accepted only if the refinement makes it the certified optimum
    status = "optimal" if res.info.status_val == 1 else f"inexact ({res.info.status})"
    lam = np.array(res.y, dtype=float, copy=True) if m else np.zeros(0)
    return QPAnswer(x, lam if np.isfinite(lam).all() else None, status, dt)


def _solve_qpsolvers(qp: LevelQP, preset: BackendPreset) -> QPAnswer:
    import qpsolvers

    lo, hi, A = qp.lo, qp.hi, qp.A
    eq = np.isfinite(lo) & np.isfinite(hi) & (lo == hi)
    up = np.isfinite(hi) & ~eq
    dn = np.isfinite(lo) & ~eq
    G = np.concatenate([A[up], -A[dn]]) if (up.any() or dn.any()) else None
    hvec = np.concatenate([hi[up], -lo[dn]]) if G is not None else None
    Aeq = A[eq].copy() if eq.any() else None
    beq = hi[eq].copy() if eq.any() else None
    problem = qpsolvers.Problem(np.diag(qp.h), qp.f.copy(), G, hvec, Aeq, beq)
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            options: dict[str, Any] = dict(preset.options)
            sol = qpsolvers.solve_problem(problem, solver=preset.solver, **options)
    except Exception as exc:  # qpsolvers' or the backend's own exception (e.g. OSQPException)
        raise SolverError(f"backend {preset.name!r} raised at {qp.label}: {exc}") from exc
    dt = time.perf_counter() - t0
    if sol.x is None or not np.all(np.isfinite(sol.x)):
        return QPAnswer(None, None, "not found", dt)
    # a point without success (iteration or time limit) is kept as an inexact answer: it is
    # accepted only if the refinement makes it the certified optimum (solve_level_qp)
    status = "optimal" if sol.found else "inexact (not found)"
    x = np.array(sol.x, dtype=float, copy=True)  # proxsuite returns views: copy
    lam: FloatArray | None = None
    z = None if sol.z is None else np.asarray(sol.z, dtype=float)
    y = None if sol.y is None else np.asarray(sol.y, dtype=float)
    n_up = int(up.sum())
    n_g = n_up + int(dn.sum())
    if (G is None or (z is not None and z.shape == (n_g,))) and (
        Aeq is None or (y is not None and y.shape == (int(eq.sum()),))
    ):
        lam = np.zeros(A.shape[0])
        if G is not None and z is not None:
            lam[up] += z[:n_up]
            lam[dn] -= z[n_up:]
        if Aeq is not None and y is not None:
            lam[eq] = y
        if not np.all(np.isfinite(lam)):
            lam = None
    return QPAnswer(x, lam, status, dt)


#: Iterations of the exact active-set method (:func:`refine`) from the previous call's answer
#: before a level with a :class:`WarmStart` calls its backend (an active set that changes by a
#: row or two between control steps).
REUSE_ITERATIONS = 8

#: Adapters that keep a persistent solver object in a :class:`LevelMemory`.
_PERSISTENT = {"osqp-native", "proxqp-native", "piqp-native"}


def _solve_once(qp: LevelQP, preset: BackendPreset, memory: LevelMemory | None = None) -> QPAnswer:
    """One backend call (and its ``retries`` when it returns nothing, on fresh objects);
    ``memory``: the level's persistent object, for the adapters that have one."""
    if preset.solver == "daqp-native":
        solve = _solve_daqp_native
    elif preset.solver == "proxqp-native":
        solve = _solve_proxqp_native
    elif preset.solver == "osqp-native":
        solve = _solve_osqp_native
    elif preset.solver == "piqp-native":
        solve = _solve_piqp_native
    else:
        solve = _solve_qpsolvers
    if memory is not None and preset.solver in _PERSISTENT:
        answer = solve(qp, preset, memory)  # type: ignore[call-arg]
    else:
        answer = solve(qp, preset)
    elapsed = answer.solve_time
    for extra in preset.retries:
        if answer.v is not None:
            break
        logger.debug(
            "%s: %s failed (%s), retrying with %s", qp.label, preset.name, answer.status, extra
        )
        answer = solve(qp, replace(preset, options={**preset.options, **extra}, retries=()))
        elapsed += answer.solve_time
    answer.solve_time = elapsed
    return answer


def _held_exactly(qp: LevelQP, v: FloatArray, lam: FloatArray) -> bool:
    """Whether every row with a clearly nonzero multiplier sits at its bound to ``1e-9 (1 +
    |bound|)``. :func:`kkt_certificate` allows ``1e-7``: a first-order backend's answer ``2e-8``
    short of its bound passes it (a neighbouring point's certificate) and then goes through
    the exact polish instead of being accepted as it is."""
    if lam.size == 0:
        return True
    big = np.abs(lam) > 1e-9 * max(1.0, float(np.abs(lam).max()))
    if not big.any():
        return True
    bound = np.where(lam > 0, qp.hi, qp.lo)[big]
    gap = np.abs((qp.A[big] @ v) - bound)
    return bool((gap <= 1e-9 * (1.0 + np.abs(bound))).all())


#: a certified answer whose stationarity residual is above this (relative, as in
#: :func:`kkt_certificate`) is compared with the cold refinement's (see :func:`_certify`)
LOOSE_STATIONARITY = 1e-12


def _certify(
    qp: LevelQP, answer: QPAnswer, tol: float, unbiased: bool, polish: bool = True
) -> tuple[FloatArray, FloatArray | None, bool] | None:
    """The certified optimum from a backend's answer (:func:`_certify_first`), or, when that
    answer passed the certificate with a stationarity residual above round-off
    (:data:`LOOSE_STATIONARITY`), the cold refinement's point if it is certified too and its
    objective is not higher. A residual of 1e-10 passes the certificate (``1e-9 s``), but on a
    direction of curvature ~1e-17 (a lower task's rows nearly blind to a face of the frozen
    rows: bar_hqp's centering at t = 13.340 s, one singular value 7e-9) it stands for a point
    0.04 from the optimum whose objective is 1e-11 higher; the cold refinement, from the known
    feasible point, reaches the optimum (residual 2e-16)
    (``tests/solvers/test_flat_centering.py``)."""
    first = _certify_first(qp, answer, tol, unbiased, polish)
    if first is None or first[1] is None or not polish:
        return first
    v, lam = first[0], first[1]
    h = qp.h if qp.h_true is None else qp.h_true
    g = h * v + qp.f
    scale = max(1.0, float(np.abs(g).max(initial=0.0)), float(np.abs(lam).max(initial=0.0)))
    if qp.A.shape[0]:
        g = g + qp.A.T @ lam
    if float(np.abs(g).max(initial=0.0)) <= LOOSE_STATIONARITY * scale:
        return first
    cold = refine(qp, None, None)
    if cold is None:
        return first
    v_c, lam_c = cold
    if kkt_certificate(qp, v_c, lam_c) is not None or check_qp_answer(qp, v_c, tol=tol) is not None:
        return first

    def objective(x: FloatArray) -> float:
        return float(0.5 * (h * x) @ x + qp.f @ x)

    if objective(v_c) <= objective(v):
        return v_c, lam_c, True
    return first


def _certify_first(
    qp: LevelQP, answer: QPAnswer, tol: float, unbiased: bool, polish: bool = True
) -> tuple[FloatArray, FloatArray | None, bool] | None:
    """The certified optimum from a backend's answer: ``(v, lam, refined)`` or None.

    The answer as it is when it carries no ``mu`` bias (``unbiased``: no flat coordinate, or
    ``mu v_F`` negligible) and its own multipliers pass :func:`kkt_certificate` on the unbiased
    problem; otherwise the exact active-set refinement (:func:`refine`) warm-started at it,
    certified the same way (if that fails, the same refinement started cold at
    ``qp.v_feasible``, recorded in ``answer.status``), and only from a finite answer that meets
    the rows within
    ``max(1e-2, 100 tol)`` (refinement makes an answer exact; it does not stand in for a
    backend that returned garbage). Either way the point also passes
    :func:`check_qp_answer` at the preset's tolerance."""
    v, lam = answer.v, answer.lam
    if v is None or v.shape != (qp.n,) or not np.isfinite(v).all():
        return None  # a backend's NaN is its failure, never a start for the refinement
    if check_qp_answer(qp, v, tol=max(1e-2, 100.0 * tol)) is not None:
        return None  # nor is a point far from feasible: the refinement fixes accuracy only
    if (
        unbiased
        and lam is not None
        and kkt_certificate(qp, v, lam) is None
        and check_qp_answer(qp, v, tol=tol) is None
        and (not polish or _held_exactly(qp, v, lam))
    ):
        return v, lam, False
    if not polish:
        return None
    if lam is not None:
        # the active set the backend's multipliers name, solved exactly (cheap: one small
        # system); most answers of an active-set backend are certified here
        polished = polish_kkt(qp, answer)
        if (
            polished is not None
            and kkt_certificate(qp, *polished) is None
            and check_qp_answer(qp, polished[0], tol=tol) is None
        ):
            return polished[0], polished[1], True
    for start in ((v, lam), (None, None)):
        # warm at the backend's answer; then cold, from the known feasible point (a backend's
        # active set can lead the warm refinement into a far minimizer it cannot resolve)
        refined = refine(qp, *start)
        if refined is None:
            continue
        v_r, lam_r = refined
        if kkt_certificate(qp, v_r, lam_r) is None and check_qp_answer(qp, v_r, tol=tol) is None:
            if start[0] is None:
                answer.status += " (refined cold)"
            return v_r, lam_r, True
    return None


def solve_level_qp(qp: LevelQP, preset: BackendPreset, warm: WarmStart | None = None) -> QPAnswer:
    """Solve ``qp`` with ``preset``'s backend and return its *certified* optimum.

    Rows are first scaled to unit norm (:func:`normalized_rows`). The backend solves at the
    preset's (natural) tolerances, with a curvature ``mu`` on flat coordinates if the preset has
    one; its answer is accepted only through :func:`_certify`: as it is when its multipliers
    meet the KKT conditions of the *unbiased* problem, else after the exact active-set
    refinement (:func:`refine`) does. A mu-biased answer is never accepted as the optimum. When
    the certificate fails, the backend re-solves with the preset's ``tight`` options, and
    (backends with ``mu``, which may report a false infeasibility on degenerate, badly scaled
    problems) with ``mu`` 100 times larger, up to 1e-2; the refinement removes the larger bias.

    With a :class:`WarmStart` ``warm`` (and the refinement allowed), the level's previous
    active set (and the one before it) is tried first: the exact KKT point with those rows held
    (:func:`kkt_on_active_set`), else at most :data:`REUSE_ITERATIONS` iterations of
    :func:`refine` from the previous answer, is accepted, without a backend call, when it passes
    the same certificate (:func:`kkt_certificate` and :func:`check_qp_answer`) as any other answer;
    otherwise the first backend call runs on the level's persistent solver object
    (``update`` of its data) where the adapter has one. A level
    that is not certified on that call loses its persistent object; one that fails altogether
    is forgotten.

    Raise :class:`NumericalError` on bad input and :class:`SolverError` (naming the backend and
    ``qp.label``) when no answer can be certified: the level then goes to the next solver of a
    fallback chain, which reports it.
    """
    check_qp_input(qp)
    qp = normalized_rows(qp)
    tol = preset.tolerance
    memory = warm.memory(qp) if warm is not None else None
    if (
        warm is not None
        and warm.reuse_active_set
        and memory is not None
        and memory.side is not None
        and preset.polish
    ):
        t0 = time.perf_counter()
        kkt = None
        for side in (memory.side, memory.other_side):
            if side is None:
                continue
            kkt = kkt_on_active_set(qp, side != 0, side > 0)
            if kkt is not None and kkt_certificate(qp, *kkt) is None:
                break
            kkt = None
        if kkt is None:
            # the active set changed: a few exact active-set iterations from the last answer
            kkt = refine(qp, memory.v, memory.lam, max_iter=REUSE_ITERATIONS)
        if (
            kkt is not None
            and kkt_certificate(qp, *kkt) is None
            and check_qp_answer(qp, kkt[0], tol=tol) is None
        ):
            memory.remember(qp, *kkt)
            warm.stats["reused"] += 1
            return QPAnswer(
                kkt[0],
                kkt[1],
                "optimal (previous active set)",
                time.perf_counter() - t0,
                polished=True,
                certified=True,
                reused=True,
            )
    try:
        return _solve_certified(qp, preset, tol, warm, memory)
    except SolverError:
        if warm is not None:
            warm.forget(qp)
        raise


def _solve_certified(
    qp: LevelQP,
    preset: BackendPreset,
    tol: float,
    warm: WarmStart | None,
    memory: LevelMemory | None,
) -> QPAnswer:
    """The backend attempts of :func:`solve_level_qp` on the row-normalized ``qp``."""
    flat = np.zeros(qp.n, dtype=bool) if qp.h_true is None else (qp.h_true == 0.0) & (qp.h > 0.0)
    has_flat = bool(flat.any())
    mus: list[float] = [0.0]
    if has_flat:
        mu0 = float(qp.h[flat].max())
        mus = [mu0]
        while mus[-1] * 100.0 <= 1e-2 * (1 + 1e-9):
            mus.append(mus[-1] * 100.0)
    attempts: list[tuple[BackendPreset, float]] = [(preset, mus[0])]
    if preset.tight:
        attempts.append((replace(preset, options={**preset.options, **preset.tight}), mus[0]))
    attempts += [(preset, mu) for mu in mus[1:]]
    solve_time = 0.0
    reason = "not solved"
    persistent = memory is not None and preset.solver in _PERSISTENT
    for i, (attempt, mu) in enumerate(attempts):
        q = qp
        if has_flat and mu != mus[0]:
            h = qp.h.copy()
            h[flat] = mu
            q = LevelQP(h, qp.f, qp.A, qp.lo, qp.hi, qp.v_feasible, qp.label, qp.h_true)
        mem = memory if i == 0 else None
        if mem is not None and persistent and warm is not None:
            warm.stats["persistent" if mem.solver is not None else "setups"] += 1
        # the first attempt on the level's memory (its persistent object); the
        # re-solves on fresh objects, cold (nothing of a failed call carries over)
        answer = _solve_once(q, attempt, mem) if mem is not None else _solve_once(q, attempt)
        solve_time += answer.solve_time
        if answer.v is None:
            reason = f"no solution returned (status: {answer.status})"
            logger.debug("%s: %s failed with mu=%g: %s", qp.label, preset.name, mu, answer.status)
            if mem is not None:
                mem.solver = None
            continue
        t0 = time.perf_counter()
        unbiased = answer.v.shape != (qp.n,) or not has_flat
        unbiased = unbiased or float(np.abs(answer.v[flat]).max()) * mu <= 1e-15 * (
            1.0 + float(np.abs(qp.f).max(initial=0.0))
        )
        certified = _certify(qp, answer, tol, unbiased, preset.polish)
        solve_time += time.perf_counter() - t0
        if certified is not None:
            answer.v, lam, answer.polished = certified
            answer.lam = lam
            answer.certified = True
            answer.solve_time = solve_time
            if memory is not None:
                memory.remember(qp, answer.v, lam)
            return answer
        if mem is not None:
            mem.solver = None  # reset: the next call sets the backend up afresh
        failure = check_qp_answer(qp, answer.v, tol=tol)
        reason = "answer not certified by the KKT conditions" + (
            f" ({failure})" if failure else " (feasible, but not provably optimal)"
        )
        reason += f" (status: {answer.status})"
        logger.debug("%s: %s: %s", qp.label, preset.name, reason)
    raise SolverError(f"backend {preset.name!r} failed at {qp.label}: {reason}")
