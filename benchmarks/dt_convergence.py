"""Integration-step study of the case study: runs each config at dt = 1 ms and 10 ms and reports
(1) the largest difference of the recorded signals q3, d13, xi1, xi3 between the two steps, and
(2) for CLIK, the largest difference of the pose error with and without secondary tasks at each
step (the paper's Fig. 6 claim: they differ only by integration error, which shrinks with dt).
``bar_clik_secondary`` runs as shipped (``activation: continuous``) and, for contrast, with the
paper's binary activation (``bar_clik_secondary@binary``): task b then switches on and off around
d = 0.40 and the two steps disagree by far more than the Euler error.

    python benchmarks/dt_convergence.py [--out benchmarks/dt_convergence.json] [--duration 44]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from dexik.config.build import load_experiment
from dexik.experiment import run_experiment

ROOT = Path(__file__).resolve().parents[1]
#: (label, config, overrides)
CONFIGS = [
    ("bar_clik_primary", "bar_clik_primary", []),
    ("bar_clik_secondary", "bar_clik_secondary", []),
    ("bar_clik_secondary@binary", "bar_clik_secondary", ["resolution.activation=binary"]),
    ("bar_hqp", "bar_hqp", []),
]
SIGNALS = ["q3", "d13", "xi1", "xi3"]


def run(name: str, dt: float, duration: float, extra: list[str]):
    exp = load_experiment(
        ROOT / "configs" / f"{name}.yaml",
        overrides=[f"simulation.dt={dt}", f"simulation.duration={duration}", *extra],
        figures=False,
    )
    t0 = time.perf_counter()
    history, _ = run_experiment(exp)
    return history, time.perf_counter() - t0


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=None)
    p.add_argument("--duration", type=float, default=44.0)
    args = p.parse_args()
    results: dict[str, object] = {"machine": platform.platform(), "duration": args.duration}
    hist: dict[tuple[str, float], object] = {}
    for name, config, extra in CONFIGS:
        for dt in (0.001, 0.01):
            h, wall = run(config, dt, args.duration, extra)
            hist[(name, dt)] = h
            print(f"{name} dt={dt}: {h.steps} steps, {wall:.1f} s, failure={h.failure}")
        fine, coarse = hist[(name, 0.001)], hist[(name, 0.01)]
        # compare at the coarse sample times (every 10th fine sample)
        diffs = {
            s: float(np.max(np.abs(fine.signals[s][::10] - coarse.signals[s])))
            for s in SIGNALS  # type: ignore[attr-defined]
        }
        results[name] = {"max_signal_difference_1ms_vs_10ms": diffs}
        print(f"  {name}: max |signal(1 ms) - signal(10 ms)| = {diffs}")
    for dt in (0.001, 0.01):
        a = hist[("bar_clik_primary", dt)].residuals["pose_error"]  # type: ignore[attr-defined]
        b = hist[("bar_clik_secondary", dt)].residuals["pose_error"]  # type: ignore[attr-defined]
        d = float(np.nanmax(np.abs(a - b)))
        results[f"pose_error_difference_with_without_dt_{dt}"] = d
        print(f"max |pose error with - without| at dt = {dt}: {d:.3e}")
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
