"""Time the figures and GIF of a run folder (``dexik.plots.plot_run``), as medians, with the
ratio to D (a bare numpy four-level null-space step of the case-study size, timed in the same
process just before and after), and the CPU time of the process (less sensitive than the wall
to the other jobs of a shared machine).

    python benchmarks/bench_figures.py [--runs DIR ...] [--repeat 3] [--src PATH] [--out FILE]

``--runs``: run folders written by ``dexik run`` (default: ``runs/bench_figures/bar``,
``runs/bench_figures/bar_hqp`` and ``runs/bench_figures/sphere``, made first with
``--no-figures`` from ``configs/bar_clik_secondary.yaml`` and ``configs/bar_hqp.yaml``, 44 s at
1 ms, and ``configs/sphere_hqp.yaml``).
``--src``: import dexik from another source tree (e.g. the main branch's ``src``) to measure the
code before a change in the same way. ``--out``: append the result as one JSON line (with the
machine's load averages, 1/5/15 min, before and after). Every repeat starts with the text cache
of ``dexik.plot_canvas`` emptied (where the tree has one), so that it costs what a fresh run
pays: no repeat draws its strings from the one before.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np
from baseline import d_median_us

ROOT = Path(__file__).resolve().parents[1]


def ensure_runs() -> list[Path]:
    base = ROOT / "runs" / "bench_figures"
    made = []
    for name, config in (
        ("bar", "bar_clik_secondary.yaml"),
        ("bar_hqp", "bar_hqp.yaml"),
        ("sphere", "sphere_hqp.yaml"),
    ):
        out = base / name
        if not (out / "timeseries.csv").exists():
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "dexik.cli",
                    "run",
                    str(ROOT / "configs" / config),
                    "--out",
                    str(out),
                    "--no-figures",
                ],
                check=True,
            )
        made.append(out)
    return made


def time_figures(run: Path, repeat: int) -> dict[str, object]:
    import dexik.plots as plots
    from dexik.config.build import load_experiment
    from dexik.experiment import read_timeseries

    exp = load_experiment(run / "config.resolved.yaml")
    history = read_timeseries(run / "timeseries.csv", exp.model.variable_names)
    laws = plots.gain_laws_from_tasks(exp.controller.tasks) or None
    selection = getattr(plots, "FigureSelection", None)
    extra = {}
    if selection is not None:  # the declared signal figures and outline, as a run draws them
        chosen = selection.from_resolved(exp.resolved)
        extra = {"signal_figures": chosen.signal_figures, "object_outline": chosen.outline}
    canvas = sys.modules.get("dexik.plot_canvas")
    walls, cpus = [], []
    for _ in range(repeat):
        if canvas is not None:  # every repeat draws its text from scratch, as a fresh run does
            canvas.clear_cache()
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            written = plots.plot_run(
                history,
                exp.model,
                tmp,
                trajectory=exp.trajectory,
                gain_laws=laws,
                gif=True,
                **extra,
            )
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    return {
        "run": str(run),
        "states": int(history.steps),
        "files": len(written),
        "walls_s": walls,
        "cpu_s": cpus,
        "median_s": float(np.median(walls)),
        "cpu_median_s": float(np.median(cpus)),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="*", type=Path)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--src", type=Path, help="import dexik from this source tree")
    p.add_argument("--label", default="")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    if args.src is not None:
        sys.path.insert(0, str(args.src.resolve()))
        # an editable install's import finder comes before sys.path: leave it out, so that
        # dexik is imported from --src
        sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__]
    import dexik

    runs = args.runs or ensure_runs()
    load_before = os.getloadavg()
    d_before = d_median_us()
    results = [time_figures(r, args.repeat) for r in runs]
    d_after = d_median_us()
    d = 0.5 * (d_before + d_after)
    for r in results:
        r["ratio_to_D"] = float(r["median_s"]) * 1e6 / d  # type: ignore[arg-type]
        print(
            f"{r['run']}: {r['states']} states, {r['files']} files, figures median "
            f"{r['median_s']:.2f} s over {args.repeat} = {r['ratio_to_D']:.3g} D "
            f"(CPU time median {r['cpu_median_s']:.2f} s)"
        )
    print(
        f"D = {d:.1f} us (before {d_before:.1f}, after {d_after:.1f}); dexik from {dexik.__file__}"
        f"; load average {load_before[0]:.1f} before, {os.getloadavg()[0]:.1f} after"
    )
    if args.out is not None:
        record = {
            "label": args.label,
            "dexik": str(Path(dexik.__file__).parent),
            "D_us": d,
            "D_us_before": d_before,
            "D_us_after": d_after,
            "load_average": [round(x, 2) for x in (*load_before, *os.getloadavg())],
            "results": results,
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        with args.out.open("a") as fh:
            fh.write(json.dumps(record) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
