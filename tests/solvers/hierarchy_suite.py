"""A random-hierarchy suite for the HQP backends, with an independent certified reference.

``generate(seed)`` builds one hierarchy (deterministic in ``seed``): ``n`` in 6..40 variables,
2..5 levels, and a mix of the eight kinds of :data:`KINDS` (the primary kind is
``KINDS[seed % 8]``, one to three more are drawn at random):

- ``rank_deficient``: task Jacobians of rank below their row count;
- ``conflicting``: lower equality levels that cannot be met in the null space of higher ones;
- ``infeasible_lower``: inequality rows of a lower level, in the span of a higher equality level,
  whose bounds exclude the value the higher level fixes;
- ``infeasible_top``: contradictory inequality rows in the top level;
- ``scaled``: rows (with their targets or bounds) scaled by ``10**U(-2, 2)``;
- ``degenerate``: inequality rows with ``lower == upper``;
- ``repeated``: rows repeated within a level and across levels (with other targets/bounds);
- ``mixed``: levels holding both equality and inequality rows.

A level is ``(A, b, C, l, u)``; its objective is ``F_k(x) = ||A x - b||^2 + ||w(x)||^2`` with
``w_i = max(0, l_i - c_i x, c_i x - u_i)``, and the lexicographic optimum minimizes ``F_1``,
then ``F_2`` among the minimizers of ``F_1``, ..., then ``||x||^2`` (unique).

The reference (:func:`reference`) shares no code with ``dexik``: it works in the full ``x`` space
with explicit slacks (dexik works in null-space coordinates) and solves every level by a proximal
cascade of strictly convex QPs through ``quadprog`` (Goldfarb-Idnani dual active set), then
solves the KKT system of the *unbiased* level on the active set quadprog found and accepts the
point only when the KKT certificate holds (primal feasible, stationary, multipliers of the right
sign, all to ~1e-9). The minimizer set of level ``k`` is exactly
``{A_k x = A_k x*, l - w^lo* <= C_k x <= u + w^up*}`` (``F_k`` is a sum of convex functions of
``A_k x`` and ``c_i x``, strictly convex where it is not constant), which the next levels get as
constraints. A hierarchy whose reference cannot be certified is reported as such (``None``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = (
    "rank_deficient",
    "conflicting",
    "infeasible_lower",
    "infeasible_top",
    "scaled",
    "degenerate",
    "repeated",
    "mixed",
)

SUITE_SEED = 14_2026

Level = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass
class Hierarchy:
    seed: int
    n: int
    levels: list[Level]
    kinds: tuple[str, ...]


def _rows(rng: np.random.Generator, m: int, n: int, deficient: bool) -> np.ndarray:
    if deficient and m >= 2:
        r = int(rng.integers(1, min(m, n)))
        return rng.standard_normal((m, r)) @ rng.standard_normal((r, n)) / np.sqrt(r)
    return rng.standard_normal((m, n))


def _bounds(
    rng: np.random.Generator, cx0: np.ndarray, degenerate: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds around ``cx0`` (a point that meets them), some one-sided, some tight."""
    m = cx0.size
    width = rng.uniform(0.0, 1.5, m)
    shift = rng.uniform(-1.0, 1.0, m) * width
    l = cx0 + shift - width * rng.uniform(0.0, 1.0, m)
    u = cx0 + shift + width * rng.uniform(0.0, 1.0, m)
    # some rows exclude cx0 (binding or infeasible for the level alone)
    out = rng.random(m) < 0.3
    l[out] = cx0[out] + rng.uniform(0.05, 1.0, int(out.sum()))
    u[out] = l[out] + rng.uniform(0.0, 1.0, int(out.sum()))
    side = rng.random(m)
    l[side < 0.2] = -np.inf
    u[(side >= 0.2) & (side < 0.4)] = np.inf
    if degenerate:
        pin = (rng.random(m) < 0.4) & np.isfinite(l)
        u[pin] = l[pin]
    return l, u


def generate(seed: int) -> Hierarchy:
    """One hierarchy of the suite (see the module docstring)."""
    rng = np.random.default_rng([SUITE_SEED, seed])
    primary = KINDS[seed % len(KINDS)]
    extra = rng.choice(len(KINDS), size=int(rng.integers(1, 4)), replace=False)
    kinds = tuple(sorted({primary, *(KINDS[i] for i in extra)}))
    has = set(kinds)
    n = int(rng.integers(6, 41))
    p = int(rng.integers(2, 6))
    x0 = rng.standard_normal(n)  # meets the non-conflicting rows
    budget = n + (n // 2 if "conflicting" in has else -max(1, n // 5))
    levels: list[Level] = []
    eq_above: list[tuple[np.ndarray, np.ndarray]] = []
    all_rows: list[tuple[np.ndarray, float]] = []
    for k in range(p):
        share = max(1, int(budget * rng.uniform(0.5, 1.5) / p))
        want_eq = rng.random() < 0.5
        mixed = "mixed" in has and rng.random() < 0.7
        me = share if want_eq and not mixed else (share // 2 if mixed else 0)
        mi = share - me if (mixed or not want_eq) else 0
        if k == 0 and "infeasible_top" in has:
            mi = max(mi, 2)
        deficient = "rank_deficient" in has and rng.random() < 0.6
        A = _rows(rng, me, n, deficient)
        b = A @ x0
        if "conflicting" in has and k > 0 and me:
            b = b + rng.standard_normal(me)
        elif rng.random() < 0.2 and me:
            b = b + 0.1 * rng.standard_normal(me)
        C = _rows(rng, mi, n, deficient)
        l, u = _bounds(rng, C @ x0, "degenerate" in has)
        if k == 0 and "infeasible_top" in has and mi >= 2:
            # row 1 repeats row 0 with disjoint bounds; maybe a third row is their sum
            C[1] = C[0] * rng.uniform(0.5, 2.0)
            c0 = float(C[0] @ x0)
            l[0], u[0] = c0 + 0.5, c0 + 1.0
            s = C[1, 0] / C[0, 0]
            l[1], u[1] = s * (c0 - 1.0) - 0.5, s * (c0 - 1.0)
        if k > 0 and "infeasible_lower" in has and eq_above and mi and rng.random() < 0.7:
            Ah, bh = eq_above[int(rng.integers(len(eq_above)))]
            if Ah.shape[0]:
                j = int(rng.integers(mi))
                R = rng.standard_normal(Ah.shape[0])
                C[j] = R @ Ah
                val = float(R @ bh)
                gap = rng.uniform(0.1, 1.0)
                if rng.random() < 0.5:
                    l[j], u[j] = val + gap, val + gap + rng.uniform(0.0, 1.0)
                else:
                    l[j], u[j] = -np.inf, val - gap
        if "repeated" in has and all_rows and rng.random() < 0.7:
            for _ in range(int(rng.integers(1, 3))):
                row, val = all_rows[int(rng.integers(len(all_rows)))]
                if me and rng.random() < 0.5:
                    A[int(rng.integers(me))] = row
                    b[int(rng.integers(me))] = val + (0.3 * rng.standard_normal())
                elif mi:
                    j = int(rng.integers(mi))
                    C[j] = row
                    l[j], u[j] = val - rng.uniform(0, 0.5), val + rng.uniform(0, 0.5)
        if "repeated" in has and me >= 2 and rng.random() < 0.5:
            A[-1] = A[0]
            b[-1] = b[0] + 0.2 * rng.standard_normal()
        if "repeated" in has and mi >= 2 and rng.random() < 0.5:
            C[-1] = -C[0]
            l[-1], u[-1] = -u[0], -l[0]
        if "scaled" in has:
            sa = 10.0 ** rng.uniform(-2, 2, me)
            sc = 10.0 ** rng.uniform(-2, 2, mi)
            A, b = A * sa[:, None], b * sa
            C, l, u = C * sc[:, None], l * sc, u * sc
        levels.append((A, b, C, l, u))
        eq_above.append((A, b))
        all_rows += [(A[i], float(b[i])) for i in range(me)]
        all_rows += [(C[i], float(C[i] @ x0)) for i in range(mi)]
    if all(lev[0].shape[0] + lev[2].shape[0] == 0 for lev in levels):
        levels[0] = (rng.standard_normal((1, n)), rng.standard_normal(1), *levels[0][2:])
    return Hierarchy(seed, n, levels, kinds)


def level_objective(level: Level, x: np.ndarray) -> float:
    A, b, C, l, u = level
    cx = C @ x
    w = np.maximum(0.0, np.maximum(l - cx, cx - u))
    r = A @ x - b
    return float(r @ r + w @ w)


def level_violations(level: Level, x: np.ndarray) -> np.ndarray:
    _, _, C, l, u = level
    cx = C @ x
    return np.maximum(0.0, np.maximum(l - cx, cx - u))


# --------------------------------------------------------------------------------------------
# the reference: proximal quadprog cascade in x space, certified by KKT


@dataclass
class _Constraints:
    """``E x = e`` and ``lo <= G x <= hi`` in the full x space (rows of unit norm)."""

    n: int
    E: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    e: np.ndarray = field(default_factory=lambda: np.zeros(0))
    G: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hi: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.E = np.zeros((0, self.n))
        self.G = np.zeros((0, self.n))

    def add_eq(self, A: np.ndarray, vals: np.ndarray) -> None:
        if not A.shape[0]:
            return
        nrm = np.linalg.norm(A, axis=1)
        keep = nrm > 0
        self.E = np.vstack([self.E, A[keep] / nrm[keep, None]])
        self.e = np.concatenate([self.e, vals[keep] / nrm[keep]])

    def add_ineq(self, C: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        G = list(self.G)
        glo, ghi = list(self.lo), list(self.hi)
        for i in range(C.shape[0]):
            nrm = float(np.linalg.norm(C[i]))
            if nrm == 0.0 or not (np.isfinite(lo[i]) or np.isfinite(hi[i])):
                continue
            c, a, z = C[i] / nrm, lo[i] / nrm, hi[i] / nrm
            # merge repeated rows (or negated ones): intersect the bounds
            for j in range(len(G)):
                if np.abs(G[j] - c).max() < 1e-12:
                    glo[j], ghi[j] = max(glo[j], a), min(ghi[j], z)
                    break
                if np.abs(G[j] + c).max() < 1e-12:
                    glo[j], ghi[j] = max(glo[j], -z), min(ghi[j], -a)
                    break
            else:
                G.append(c)
                glo.append(a)
                ghi.append(z)
        keep_G, keep_lo, keep_hi = [], [], []
        for c, a, z in zip(G, glo, ghi, strict=True):
            if np.isfinite(a + z) and z - a <= 1e-11 * (
                1.0 + abs(a)
            ):  # lower == upper (up to round-off): equality
                self.add_eq(c[None], np.array([0.5 * (a + z)]))
            else:
                keep_G.append(c)
                keep_lo.append(a)
                keep_hi.append(z)
        self.G = np.array(keep_G).reshape(len(keep_G), self.n)
        self.lo = np.array(keep_lo)
        self.hi = np.array(keep_hi)

    def independent_eq(self) -> tuple[np.ndarray, np.ndarray]:
        """``E x = e`` reduced to independent rows (SVD); the system is consistent by
        construction (every row was pinned at one point)."""
        if not self.E.shape[0]:
            return np.zeros((0, self.n)), np.zeros(0)
        U, s, Vt = np.linalg.svd(self.E, full_matrices=False)
        r = int(np.sum(s > 1e-10 * s[0]))
        return Vt[:r], (U[:, :r].T @ self.e) / s[:r]


def _kkt_solve(
    H: np.ndarray, g: np.ndarray, Aa: np.ndarray, ba: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Min-norm solution of ``[[H, Aa^T], [Aa, 0]] [x; lam] = [-g; ba]`` (``H x + g + Aa^T lam
    = 0``, ``Aa x = ba``), or None if inconsistent."""
    nv, na = H.shape[0], Aa.shape[0]
    if nv + na == 0:
        return np.zeros(0), np.zeros(0)
    K = np.zeros((nv + na, nv + na))
    K[:nv, :nv] = H
    K[:nv, nv:] = Aa.T
    K[nv:, :nv] = Aa
    rhs = np.concatenate([-g, ba])
    # rank cutoff absolute for a tiny K (a level whose rows the pinned ones already fix)
    U, sv, Vt = np.linalg.svd(K)
    keep = sv > 1e-12 * max(1.0, float(sv[0]))
    sol = Vt[keep].T @ ((U[:, keep].T @ rhs) / sv[keep])
    if np.abs(K @ sol - rhs).max() > 1e-9 * (1.0 + np.abs(rhs).max(initial=0.0)):
        return None
    return sol[:nv], sol[nv:]


def _solve_certified(
    H: np.ndarray,
    g: np.ndarray,
    Aeq: np.ndarray,
    beq: np.ndarray,
    Ain: np.ndarray,
    bin_: np.ndarray,
    prox_iterations: int = 30,
) -> np.ndarray | None:
    """``min 1/2 v^T H v + g^T v  s.t.  Aeq v = beq, Ain v >= bin`` (H positive semidefinite),
    exact: proximal quadprog iterations, each followed by the KKT solve on quadprog's active set;
    the first point that passes the certificate is returned (None if none does)."""
    import quadprog

    nv = H.shape[0]
    scale = max(1.0, float(np.abs(np.diag(H)).max(initial=0.0)))
    eps = 1e-7 * scale
    v = np.zeros(nv)
    Cq = np.vstack([Aeq, Ain]).T if (Aeq.shape[0] + Ain.shape[0]) else np.zeros((nv, 0))
    bq = np.concatenate([beq, bin_])
    meq = Aeq.shape[0]
    if Cq.shape[1] == 0:  # unconstrained: the min-norm stationary point
        sol = _kkt_solve(H, g, np.zeros((0, nv)), np.zeros(0))
        return None if sol is None else sol[0]
    for _ in range(prox_iterations):
        try:
            v_new, _, _, _, lag, iact = quadprog.solve_qp(
                H + eps * np.eye(nv), -(g - eps * v), Cq, bq, meq
            )
        except ValueError:
            return None
        active = np.zeros(Cq.shape[1], dtype=bool)
        active[:meq] = True
        idx = np.asarray(iact, dtype=int) - 1
        idx = idx[(idx >= meq) & (idx < Cq.shape[1])]
        active[idx[lag[idx] > 0.0]] = True
        Aa = Cq[:, active].T
        ba = bq[active]
        # the KKT point nearest quadprog's: x = v_new + dx with the minimum-norm dx
        sol = _kkt_solve(H, g + H @ v_new, Aa, ba - Aa @ v_new)
        if sol is not None:
            x, lam = v_new + sol[0], sol[1]
            mult = -lam  # H x + g - Aa^T mu = 0 with mu >= 0 for >= rows (quadprog's sign)
            ok_dual = bool(np.all(mult[meq:] >= -1e-9 * (1.0 + np.abs(mult).max(initial=0.0))))
            feas = np.all(Ain @ x >= bin_ - 1e-9 * (1.0 + np.abs(bin_)))
            feas_eq = np.all(np.abs(Aeq @ x - beq) <= 1e-9 * (1.0 + np.abs(beq)))
            if ok_dual and feas and feas_eq:
                return x
        if np.abs(v_new - v).max() <= 1e-15 * (1.0 + np.abs(v).max()):
            break
        v = v_new
    return None


def _ineq_rows(G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``lo <= G v <= hi`` as ``R v >= r`` (infinite sides dropped)."""
    fl, fh = np.isfinite(lo), np.isfinite(hi)
    return np.vstack([G[fl], -G[fh]]), np.concatenate([lo[fl], -hi[fh]])


def reference(h: Hierarchy) -> np.ndarray | None:
    """The certified lexicographic optimum of ``h`` (see the module docstring), or None.

    Each level is solved in ``x = x_p + Z z`` (``Z`` an orthonormal basis of the null space of
    the pinned equalities ``E``, ``x_p`` their minimum-norm solution) with one slack per
    inequality row; frozen inequality bounds are widened by ``1e-10 (1 + |bound|)`` so that
    quadprog never sees a feasible set of zero width made infeasible by round-off.
    """
    n = h.n
    cons = _Constraints(n)
    levels = [*h.levels, (np.eye(n), np.zeros(n), np.zeros((0, n)), np.zeros(0), np.zeros(0))]
    x = np.zeros(n)
    for k, (A, b, C, l, u) in enumerate(levels):
        last = k == len(levels) - 1
        rows = np.flatnonzero(np.isfinite(l) | np.isfinite(u))
        Cb, lb, ub = C[rows], l[rows], u[rows]
        mi = rows.size
        if A.shape[0] == 0 and mi == 0:
            continue
        Eeq, eeq = cons.independent_eq()
        if Eeq.shape[0]:
            xp = Eeq.T @ eeq  # rows of Eeq are orthonormal
            _, _, Vt = np.linalg.svd(Eeq, full_matrices=True)
            Z = Vt[Eeq.shape[0] :].T
        else:
            xp, Z = np.zeros(n), np.eye(n)
        r = Z.shape[1]
        nv = r + mi
        AZ = A @ Z
        if AZ.size:  # drop the directions the pinned rows fix (round-off, not curvature)
            Ua, sa, Vta = np.linalg.svd(AZ, full_matrices=False)
            ka = sa > 1e-10 * max(float(np.linalg.norm(A)), 1e-300)
            AZ = (Ua[:, ka] * sa[ka]) @ Vta[ka]
        H = np.zeros((nv, nv))
        H[:r, :r] = AZ.T @ AZ
        H[r:, r:] = np.eye(mi)
        g = np.zeros(nv)
        g[:r] = AZ.T @ (A @ xp - b)
        widen_lo = cons.lo - 1e-10 * (1.0 + np.abs(cons.lo))
        widen_hi = cons.hi + 1e-10 * (1.0 + np.abs(cons.hi))
        GZ = np.hstack([cons.G @ Z, np.zeros((cons.G.shape[0], mi))])
        gx = cons.G @ xp
        R1, r1 = _ineq_rows(GZ, widen_lo - gx, widen_hi - gx)
        # l <= c x - s <= u, rows scaled to unit norm
        CS = np.hstack([Cb @ Z, -np.eye(mi)])
        nrm = np.linalg.norm(CS, axis=1)
        nrm[nrm == 0.0] = 1.0
        cx = Cb @ xp
        R2, r2 = _ineq_rows(CS / nrm[:, None], (lb - cx) / nrm, (ub - cx) / nrm)
        Ain = np.vstack([R1, R2])
        bin_ = np.concatenate([r1, r2])
        keep = np.linalg.norm(Ain, axis=1) > 1e-12
        if (bin_[~keep] > 1e-9).any():
            return None
        v = _solve_certified(H, g, np.zeros((0, nv)), np.zeros(0), Ain[keep], bin_[keep])
        if v is None:
            return None
        x = xp + Z @ v[:r]
        if last:
            return x
        cx = Cb @ x
        w_lo = np.maximum(0.0, lb - cx)
        w_hi = np.maximum(0.0, cx - ub)
        cons.add_eq(A, A @ x)
        cons.add_ineq(Cb, lb - w_lo, ub + w_hi)
    return x


def perturbed(h: Hierarchy, k: int, eps: float = 1e-3) -> Hierarchy:
    """``h`` moved a little (draw ``k``), as the level problems of consecutive control steps:
    every row turned by one small rotation ``R = expm(eps S)`` of the variables (``S`` skew),
    ``A -> A R``, which keeps every structure of the kinds (ranks, rows in the span of others,
    repeated rows) exactly, and the targets and finite bounds moved by relative noise ``eps``
    (``l == u`` rows stay pinned, infinite bounds stay infinite). Same shapes."""
    import scipy.linalg

    rng = np.random.default_rng([SUITE_SEED, h.seed, 1 + k])
    S = rng.standard_normal((h.n, h.n))
    R = scipy.linalg.expm(eps * (S - S.T) / np.sqrt(h.n))

    def move(a: np.ndarray) -> np.ndarray:
        return a + eps * (1.0 + np.abs(a)) * rng.standard_normal(a.shape)

    levels: list[Level] = []
    for A, b, C, l, u in h.levels:
        pin = np.isfinite(l) & (l == u)
        l2 = np.where(np.isfinite(l), move(np.where(np.isfinite(l), l, 0.0)), l)
        u2 = np.where(np.isfinite(u), move(np.where(np.isfinite(u), u, 0.0)), u)
        u2 = np.where(pin, l2, np.maximum(u2, l2))
        levels.append((A @ R, move(b), C @ R, l2, u2))
    return Hierarchy(h.seed, h.n, levels, h.kinds)


# --------------------------------------------------------------------------------------------
# judging an answer


#: relative tolerances of "at the lexicographic optimum": level objectives and the point
F_TOL = 1e-6
X_TOL = 1e-5
#: a row the optimum meets (violation <= 1e-9) may be violated by at most this (relative)
ROW_TOL = 1e-6


def judge(h: Hierarchy, x_ref: np.ndarray, x: np.ndarray) -> str:
    """``"optimal"``, or why ``x`` is not the lexicographic optimum ``x_ref`` of ``h``:
    ``"violates a met row ..."``, ``"worse at level k ..."``, ``"better at level k"`` (the
    reference is wrong: never expected), ``"off the min-norm point ..."``."""
    if x.shape != x_ref.shape or not np.all(np.isfinite(x)):
        return "not finite"
    for k, lev in enumerate(h.levels):
        w_ref = level_violations(lev, x_ref)
        w = level_violations(lev, x)
        cx = lev[2] @ x
        bad = (w_ref <= 1e-9 * (1.0 + np.abs(cx))) & (w > ROW_TOL * (1.0 + np.abs(cx)))
        if bad.any():
            return f"violates a met row of level {k} by {float(w[bad].max()):.2g}"
    for k, lev in enumerate(h.levels):
        f_ref, f = level_objective(lev, x_ref), level_objective(lev, x)
        if f > f_ref + F_TOL * (1.0 + f_ref):
            return f"worse at level {k}: {f:.9g} vs {f_ref:.9g}"
        if f < f_ref - F_TOL * (1.0 + f_ref):
            return f"better at level {k}: {f:.9g} vs {f_ref:.9g} (reference wrong)"
    dx = float(np.linalg.norm(x - x_ref))
    if dx > X_TOL * (1.0 + float(np.linalg.norm(x_ref))):
        return f"off the min-norm point by {dx:.2g}"
    return "optimal"


def split_levels(
    A: np.ndarray,
    b: np.ndarray,
    C: np.ndarray,
    l: np.ndarray,
    u: np.ndarray,
    me: np.ndarray,
    mi: np.ndarray,
) -> list[Level]:
    """The levels of stacked rows: level k holds the next ``me[k]`` rows of ``A, b`` and the next
    ``mi[k]`` rows of ``C, l, u`` (the layout of the captured fixtures under ``data/``)."""
    out, ia, ic = [], 0, 0
    for k in range(me.size):
        sa, sc = slice(ia, ia + me[k]), slice(ic, ic + mi[k])
        out.append((A[sa], b[sa], C[sc], l[sc], u[sc]))
        ia, ic = ia + me[k], ic + mi[k]
    return out


def to_rows(levels: list[Level]) -> list:
    """The levels as dexik ``LevelRows`` (one equality and one inequality task per level)."""
    from dexik.tasks.rows import LevelRows, TaskRows

    out = []
    for k, (A, b, C, l, u) in enumerate(levels):
        tasks = []
        if A.shape[0]:
            tasks.append(TaskRows(f"eq{k}", A, feedforward=b))
        if C.shape[0]:
            tasks.append(TaskRows(f"in{k}", C, kind="inequality", lower=l, upper=u))
        out.append(LevelRows(tuple(tasks), f"L{k}"))
    return out
