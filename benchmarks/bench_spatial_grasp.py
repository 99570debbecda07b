"""The compiled spatial grasp step against the Python path, as medians and ratios to D.

D is the project's speed baseline (``baseline.py``: a bare numpy four-level recursive null-space
step of the case-study size), timed in this process just before and after each run.

Each configuration (``configs/allegro_hqp.yaml``: the Allegro URDF hand, four hard fingertips on
a ball; ``configs/sphere_hqp.yaml``: three soft fingers on a sphere; both HQP, hard > object pose
> posture) is integrated by :func:`dexik.simulate.simulate` twice on the same model, tasks and
solver object:

- ``compiled``: ``engine: auto``, the compiled spatial grasp step
  (:mod:`dexik.solvers.grasp_compiled`: model, rows, cascade and reports in one C++ call);
- ``python``: ``engine: python``, the Python model and task rows handed to the solver of the
  configuration (the path ``engine: auto`` took before the compiled step: only the cascade on
  the core).

Reported per run: the median of the per-step wall times (the step and Euler's update, as
recorded in the time history), the ratio to D, the total wall time, and the largest difference
of the states of the two runs. The runs alternate ``repeats`` times; the medians are over all
steps of all repeats.

    python benchmarks/bench_spatial_grasp.py [--repeats N] [--json PATH]

Measured (2 shared cores, load average 2.7-3.4, 5 repeats, ``bench_spatial_grasp.json``):

===================  =====  ===================  =====================  =======
configuration        D      compiled step        Python path            speedup
===================  =====  ===================  =====================  =======
allegro_hqp (510)    219    80.3 µs = 0.37 D     1474 µs = 6.73 D       18.4x
sphere_hqp (800)     212    75.9 µs = 0.36 D     1240 µs = 5.86 D       16.3x
===================  =====  ===================  =====================  =======

(D and the medians in µs; the states of the two runs agree to 8e-16.) Of a compiled step the
core call is about 25 µs at the median (model and rows ~9 µs, the cascade 15-20 µs; its levels
by Householder factorizations, ``CascadeOptions.householder_levels``), the rest the Python
around it (the trajectory sample, the watch of the task attributes, the result, Euler's
update). The means are higher than the medians on sphere_hqp: while finger 3's PIP joint
holds its upper limit (about 300 of the 800 steps) the cascade solves 3 QPs per step, about
0.7 ms (the hard level alone, 39 inequality rows over 21 variables with the rate bounds and the
joint-limit dampers on the same variables, takes 0.57 ms in 2 QPs); ``dexik.run`` of the whole
configuration takes 0.09 s (allegro_hqp) and 0.41 s (sphere_hqp).

The Allegro configuration needs the [peers] extra (example-robot-data's URDF).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import d_median_us

import dexik
from dexik.simulate import Controller, simulate

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ("configs/allegro_hqp.yaml", "configs/sphere_hqp.yaml")


def _run(exp: dexik.Experiment, engine: str) -> tuple[list[float], float, np.ndarray, set[str]]:
    c = exp.controller
    controller = Controller(c.model, c.levels, c.solver, level_names=c.level_names, engine=engine)
    t0 = time.perf_counter()
    engines: set[str] = set()
    h = simulate(controller, exp.x0, duration=exp.duration, dt=exp.dt, integrator=exp.integrator)
    wall = time.perf_counter() - t0
    if h.failure:
        raise RuntimeError(f"{engine} run failed: {h.failure}")
    out = controller.step(h.states[-1], float(h.time[-1]), exp.dt, commit=False)
    engines.add(str(out.result.info.get("engine", "python")))
    return [float(v) for v in h.step_times[:-1]], wall, h.states, engines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    results = []
    for cfg in CONFIGS:
        exp = dexik.load(ROOT / cfg)
        steps: dict[str, list[float]] = {"compiled": [], "python": []}
        walls: dict[str, list[float]] = {"compiled": [], "python": []}
        ds: list[float] = []
        diff = 0.0
        engines: dict[str, set[str]] = {}
        for _ in range(args.repeats):
            states = {}
            for label, engine in (("compiled", "auto"), ("python", "python")):
                ds.append(d_median_us(2000))
                st, wall, states[label], engines[label] = _run(exp, engine)
                steps[label] += st
                walls[label].append(wall)
            ds.append(d_median_us(2000))
            diff = max(diff, float(np.abs(states["compiled"] - states["python"]).max()))
        D = statistics.median(ds)
        row = {"config": cfg, "D_us": round(D, 1), "max_state_difference": diff}
        for label in ("compiled", "python"):
            med = statistics.median(steps[label]) * 1e6
            row[label] = {
                "engine": sorted(engines[label]),
                "median_step_us": round(med, 1),
                "ratio_to_D": round(med / D, 3),
                "wall_s": round(statistics.median(walls[label]), 3),
                "steps": len(steps[label]) // args.repeats,
            }
        row["speedup"] = round(
            row["python"]["median_step_us"] / row["compiled"]["median_step_us"], 2
        )
        print(json.dumps(row))
        results.append(row)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
