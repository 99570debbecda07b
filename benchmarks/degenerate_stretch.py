"""bar_hqp's stretches t = 9..13.4 s and 32..35 s: the cascade's answer against the references.

Runs ``configs/bar_hqp.yaml`` (engine auto: the fused compiled step, dt 1 ms) to t = 35 s. In the
two stretches every step's rows (the LevelRows the solver got) are re-solved by the cascade on
quadprog (``HqpSolver("quadprog")``, the benchmarks' tight reference), every 10th step also by
the test suite's certified reference (``hierarchy_suite.reference``). At the steps where one of
them is more than 1e-4 from the fused answer, the rows are solved again by the compiled cascade,
the Python cascade on the default backend and an exact active-set lexicographic reference
(``tests/solvers/test_flat_centering.py``: the rows above the centering level held exactly),
and the table gives each answer's level residuals minus the optimum ``r_k*`` (the exact
reference's), its norm and its distance to the exact optimum, with the two condition numbers
that explain the gaps: the smallest nonzero singular value of the centering rows on the face of
the rows active at the answer (within the object-pose rows) and ``sigma_min`` of the stacked
object-pose and centering rows.

    python benchmarks/degenerate_stretch.py [--out benchmarks/degenerate_stretch.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests" / "solvers"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "degenerate_stretch.json"))
    ap.add_argument("--table-steps", type=int, default=8, help="worst steps tabulated")
    args = ap.parse_args()
    sys.path.insert(0, str(TESTS))
    import hierarchy_suite as hs
    from test_flat_centering import _exact_lexicographic, _null

    import dexik
    from dexik.solvers.compiled import CompiledHqpSolver
    from dexik.solvers.hqp import HqpSolver, _assemble
    from dexik.tasks.rows import stack_levels

    exp = dexik.load(str(ROOT / "configs" / "bar_hqp.yaml"))
    ctrl = exp.controller
    quadprog_cascade = HqpSolver("quadprog")
    stretches = ((9.0, 13.4), (32.0, 35.0))
    sweep: list[dict[str, float | None]] = []
    flagged: dict[int, tuple[list[hs.Level], np.ndarray]] = {}
    x = exp.x0.copy()
    ctrl.reset()
    t0 = time.perf_counter()
    last = round(stretches[-1][1] / exp.dt)
    for k in range(last + 1):
        t = k * exp.dt
        out = ctrl.step(x, t, exp.dt)
        v = np.asarray(out.result.velocity, dtype=float)
        if any(a <= t <= b for a, b in stretches):
            rows = out.levels
            n = stack_levels(rows)
            levels = [
                (d.A, d.b, d.C, d.l, d.u) for d in (_assemble(r, j, n) for j, r in enumerate(rows))
            ]
            d_q = float(np.linalg.norm(v - quadprog_cascade.solve(rows).velocity))
            d_h: float | None = None
            if k % 10 == 0:
                xr = hs.reference(hs.Hierarchy(0, n, levels, ()))
                d_h = float(np.linalg.norm(v - xr)) if xr is not None else float("nan")
            sweep.append({"t": t, "quadprog_cascade": d_q, "suite_reference": d_h})
            if d_q > 1e-4 or (d_h is not None and d_h > 1e-4):
                flagged[k] = (levels, v.copy())
        x = x + exp.dt * v
    wall = time.perf_counter() - t0

    summary = []
    for a, b in stretches:
        part = [s for s in sweep if a <= float(s["t"] or 0.0) <= b]
        dq = np.array([s["quadprog_cascade"] for s in part], dtype=float)
        dh = np.array([s["suite_reference"] for s in part if s["suite_reference"] is not None])
        summary.append(
            {
                "stretch_s": [a, b],
                "steps": len(part),
                "quadprog_cascade_max": float(dq.max()),
                "quadprog_cascade_above_1e-4": int((dq > 1e-4).sum()),
                "suite_reference_samples": int(dh.size),
                "suite_reference_uncertified": int(np.isnan(dh).sum()),
                "suite_reference_max": float(np.nanmax(dh)),
                "suite_reference_above_1e-4": int((dh > 1e-4).sum()),
            }
        )

    # the worst flagged steps, tabulated
    def worst(k: int) -> float:
        s = next(s for s in sweep if abs(float(s["t"] or 0.0) - k * exp.dt) < 1e-9)
        return max(float(s["quadprog_cascade"] or 0.0), float(s["suite_reference"] or 0.0))

    picked = sorted(sorted(flagged, key=worst, reverse=True)[: args.table_steps])
    table = []
    for k in picked:
        levels, v_fused = flagged[k]
        rows = hs.to_rows(levels)
        n = v_fused.size
        x_ex = _exact_lexicographic(levels, v_fused)
        r_star = [float(np.sqrt(hs.level_objective(lev, x_ex))) for lev in levels]
        answers = {
            "fused": v_fused,
            "compiled cascade": CompiledHqpSolver().solve(rows).velocity,
            "python cascade (default)": HqpSolver("default").solve(rows).velocity,
            "python cascade (quadprog)": quadprog_cascade.solve(rows).velocity,
        }
        xr = hs.reference(hs.Hierarchy(0, n, levels, ()))
        if xr is not None:
            answers["suite reference"] = xr
        answers["exact"] = x_ex
        A1, A3 = levels[1][0], levels[3][0]
        C = np.vstack([levels[0][2], levels[2][2]])
        lo = np.concatenate([levels[0][3], levels[2][3]])
        hi = np.concatenate([levels[0][4], levels[2][4]])
        cx = C @ x_ex
        act = np.minimum(cx - lo, hi - cx) < 1e-9
        sv = np.linalg.svd(A3 @ _null(np.vstack([A1, C[act]]), n), compute_uv=False)
        entry = {
            "t": k * exp.dt,
            "r_star": r_star,
            "active_rows_at_exact": np.flatnonzero(act).tolist(),
            "centering_sv_on_face": float(sv[0]) if sv.size else 0.0,
            "sigma_min_main_centering": float(
                np.linalg.svd(np.vstack([A1, A3]), compute_uv=False)[-1]
            ),
            "answers": {
                name: {
                    "residual_minus_rstar": [
                        float(np.sqrt(hs.level_objective(lev, a))) - r
                        for lev, r in zip(levels, r_star, strict=True)
                    ],
                    "norm": float(np.linalg.norm(a)),
                    "to_exact": float(np.linalg.norm(a - x_ex)),
                    "to_fused": float(np.linalg.norm(a - v_fused)),
                }
                for name, a in answers.items()
            },
        }
        table.append(entry)

    result = {"wall_s": wall, "summary": summary, "table": table}
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    for s in summary:
        print(json.dumps(s))
    for e in table:
        print(
            f"t = {e['t']:.3f} s  r* = {[f'{r:.3e}' for r in e['r_star']]}  centering sv on the "
            f"face {e['centering_sv_on_face']:.2e}  sigma_min[main; centering] "
            f"{e['sigma_min_main_centering']:.2e}  active {e['active_rows_at_exact']}"
        )
        for name, a in e["answers"].items():
            dr = " ".join(f"{d:+.1e}" for d in a["residual_minus_rstar"])
            print(
                f"   {name:26s} r_k - r_k*: {dr}   |x| = {a['norm']:.9f}   "
                f"to exact {a['to_exact']:.2e}   to fused {a['to_fused']:.2e}"
            )


if __name__ == "__main__":
    main()
