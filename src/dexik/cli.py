"""The ``dexik`` command line: ``run``, ``compare``, ``inspect``, ``plot``, ``schema``, ``bench``.

Exit codes: 0 success; 1 the run failed (its results up to the failure are written); 2 bad
configuration or arguments (one line naming file:line:column and key); 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from dexik import __version__
from dexik.exceptions import ConfigError, DexikError

log = logging.getLogger("dexik")


class Progress:
    """A one-line progress bar on a terminal, shown only for work longer than ``delay`` seconds
    (counted from the first report); elsewhere (a pipe, a log file) the progress is logged at
    INFO level every quarter."""

    def __init__(self, label: str, stream: TextIO | None = None, *, delay: float = 2.0) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.delay = delay
        self.start: float | None = None
        self.last = 0.0
        self.logged = 0

    def __call__(self, done: int, total: int) -> None:
        if total <= 0:
            return
        now = time.perf_counter()
        if self.start is None:
            self.start = now
        if not self.enabled:
            quarter = min(4 * done // total, 4)
            if quarter > self.logged:
                self.logged = quarter
                log.info("%s: %d%% (%d of %d)", self.label, 25 * quarter, done, total)
            return
        if now - self.start < self.delay or (now - self.last < 0.2 and done < total):
            return
        self.last = now
        frac = done / total
        bar = "#" * int(30 * frac)
        eta = (now - self.start) * (1 - frac) / max(frac, 1e-9)
        self.stream.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  eta {eta:5.1f}s")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


class MultiProgress:
    """The progress of several runs at once (``compare --jobs``): one line on a terminal,
    ``name steps 42% | name figures 10% | name queued``; elsewhere logged every quarter."""

    def __init__(self, names: Sequence[str], stream: TextIO | None = None) -> None:
        self.names = list(names)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.state = ["queued"] * len(self.names)
        self.logged: dict[tuple[int, str], int] = {}
        self.last = 0.0
        self.shown = 0

    def __call__(self, index: int, phase: str, done: int, total: int) -> None:
        if total <= 0:
            return
        figures_done = phase == "figures" and done >= total
        self.state[index] = "done" if figures_done else f"{phase} {100 * done / total:3.0f}%"
        quarter = min(4 * done // total, 4)
        if quarter > self.logged.get((index, phase), 0):
            self.logged[(index, phase)] = quarter
            if not self.enabled:
                log.info("%s: %s %d%%", self.names[index], phase, 25 * quarter)
        now = time.perf_counter()
        if self.enabled and now - self.last >= 0.2:
            self.last = now
            self.draw()

    def finished(self, index: int, word: str) -> None:
        self.state[index] = word

    def draw(self) -> None:
        if not self.enabled:
            return
        line = " | ".join(f"{n} {s}" for n, s in zip(self.names, self.state, strict=True))
        self.stream.write("\r" + line.ljust(self.shown))
        self.shown = len(line)
        self.stream.flush()

    def clear(self) -> None:
        """Erase the line (before other output)."""
        if self.enabled and self.shown:
            self.stream.write("\r" + " " * self.shown + "\r")
            self.stream.flush()
            self.shown = 0


def _out_dir(arg: str | None, name: str) -> Path:
    return Path(arg) if arg else Path("runs") / name


def cmd_run(args: argparse.Namespace) -> int:
    from dexik.config.build import load_experiment
    from dexik.experiment import run_experiment

    exp = load_experiment(
        args.config, overrides=args.set or (), figures=False if args.no_figures else None
    )
    out = _out_dir(args.out, exp.name)
    history, metrics = run_experiment(
        exp,
        out,
        progress=Progress(exp.name),
        figure_progress=Progress(f"{exp.name} figures", delay=0.5),
    )
    print(_summary(exp.name, metrics, out))
    if history.failure is not None:
        print(f"dexik: run {exp.name!r} failed: {history.failure}", file=sys.stderr)
        return 130 if history.statuses[-1:] == ["interrupted"] else 1
    return 0


def _summary(name: str, m: dict[str, Any], out: Path) -> str:
    sig = ", ".join(f"{k} [{v['min']:.4f}, {v['max']:.4f}]" for k, v in m["signals"].items())
    pe = m["pose_error"]["max"]
    t = m["timing"]
    median = t["step_median_us"]
    return (
        f"{name}: {m['steps']} steps, {m['method']}/{m['backend']}, pose error max "
        f"{pe if pe is None else f'{pe:.3g}'}, step median "
        f"{'-' if median is None else f'{median:.0f}'} us, "
        f"total {t['total_s']:.2f} s; {_status_words(m)}; {sig} -> {out}"
    )


def _status_words(m: dict[str, Any]) -> str:
    """The step statuses in words: ``43990 ok, 10 compromise (a lower level yielded ...)``."""
    from dexik.solvers.result import STATUS_WORDS, STATUSES

    counts = m.get("statuses", {})
    parts = [
        f"{counts[s]} {s} ({STATUS_WORDS[s]})" if s != "ok" else f"{counts[s]} ok"
        for s in STATUSES
        if counts.get(s)
    ]
    unmet = [
        f"{name} unmet at {lv['unmet_steps']} steps"
        for name, lv in m.get("levels", {}).items()
        if lv.get("unmet_steps")
    ]
    text = "steps: " + (", ".join(parts) or "none")
    return text + (f" [{'; '.join(unmet)}]" if unmet else "")


def _jobs(value: int | None, runs: int) -> int:
    """``compare --jobs``: at most one process per run; default one per core."""
    if value is None:
        return max(1, min(runs, os.cpu_count() or 1))
    if value < 1:
        raise ConfigError(f"compare: --jobs must be >= 1, found {value}")
    return min(value, max(runs, 1))


def _run_failed(config: str, name: str, history: Any) -> bool:
    if history.failure is None:
        return False
    print(f"dexik: run {name!r} ({config}) failed: {history.failure}", file=sys.stderr)
    return True


def cmd_compare(args: argparse.Namespace) -> int:
    from dexik.config.build import load_experiment
    from dexik.experiment import run_experiment

    figures = False if args.no_figures else None
    exps = [load_experiment(c, overrides=args.set or (), figures=figures) for c in args.configs]
    names = [e.name for e in exps]
    if len(set(names)) != len(names):
        raise ConfigError(
            f"compare: two configurations have the same name ({names}); names must differ"
        )
    jobs = _jobs(args.jobs, len(exps))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from dexik.experiment import _declared_figure_files
    from dexik.figure_files import COMPARISON_FIGURES, remove_figures

    declared = [
        name.replace(".png", "_comparison.png")
        for e in exps
        for name in _declared_figure_files(e.resolved)
    ]
    remove_figures(out, (*COMPARISON_FIGURES, *declared))  # none left from an earlier comparison
    if jobs > 1:
        return _compare_in_processes(args, exps, out, jobs, figures)
    histories = {}
    metrics = {}
    failed = False
    for config, exp in zip(args.configs, exps, strict=True):
        history, m = run_experiment(
            exp,
            out / exp.name,
            progress=Progress(exp.name),
            figure_progress=Progress(f"{exp.name} figures", delay=0.5),
        )
        print(_summary(exp.name, m, out / exp.name))
        histories[exp.name] = history
        metrics[exp.name] = m
        failed |= _run_failed(config, exp.name, history)
    _write_comparison(args, exps, out, histories, metrics)
    return 1 if failed else 0


def _write_comparison(
    args: argparse.Namespace,
    exps: Sequence[Any],
    out: Path,
    histories: dict[str, Any],
    metrics: dict[str, dict[str, Any]],
) -> None:
    """``comparison.md`` and the overlays of the runs that have results."""
    if not histories:
        return
    (out / "comparison.md").write_text(comparison_table(metrics))
    if not args.no_figures:
        import dexik.plots as plots

        plots.plot_comparison(
            histories,
            out,
            model=exps[0].model,
            trajectory=exps[0].trajectory,
            models={e.name: e.model for e in exps},
            signal_figures=plots.FigureSelection.from_resolved(exps[0].resolved).signal_figures,
        )
    print(f"comparison -> {out / 'comparison.md'}", flush=True)


def _compare_in_processes(
    args: argparse.Namespace, exps: Sequence[Any], out: Path, jobs: int, figures: bool | None
) -> int:
    """``compare --jobs N`` (N > 1): the runs in child processes (:mod:`dexik.run_pool`), the
    longest first; the comparison is written as soon as every run has its result, while the
    children still draw their own figures."""
    from dexik.run_pool import RunOutcome, RunSpec, run_pool

    specs = [
        RunSpec(str(c), tuple(args.set or ()), figures, out / e.name)
        for c, e in zip(args.configs, exps, strict=True)
    ]
    bar = MultiProgress([e.name for e in exps])
    failed = False
    if not args.no_figures:
        # imported once here, before the children fork, instead of once in each child
        import dexik.plots  # noqa: F401

    def on_outcome(index: int, outcome: RunOutcome) -> None:
        nonlocal failed
        bar.clear()
        name, config = exps[index].name, args.configs[index]
        if outcome.status == "done" and outcome.metrics is not None:
            print(_summary(name, outcome.metrics, out / name), flush=True)
            failed |= _run_failed(config, name, outcome.history)
            bar.finished(index, "figures" if exps[index].figures else "done")
        else:
            failed = True
            detail = f": {outcome.message}" if outcome.message else ""
            print(f"dexik: run {name!r} ({config}) {outcome.status}{detail}", file=sys.stderr)
            bar.finished(index, outcome.status)
        bar.draw()

    def on_results(outcomes: list[RunOutcome]) -> None:
        histories: dict[str, Any] = {}
        metrics: dict[str, dict[str, Any]] = {}
        for exp, outcome in zip(exps, outcomes, strict=True):  # the configurations' order
            if outcome.history is not None and outcome.metrics is not None:
                histories[exp.name] = outcome.history
                metrics[exp.name] = outcome.metrics
        bar.clear()
        _write_comparison(args, exps, out, histories, metrics)

    try:
        outcomes = run_pool(
            specs, exps, jobs, progress=bar, on_outcome=on_outcome, on_results=on_results
        )
    finally:
        bar.clear()
    if not any(o.history is not None for o in outcomes):
        return 1
    return 1 if failed else 0


def comparison_table(metrics: dict[str, dict[str, Any]]) -> str:
    """A markdown table of the metrics of several runs, side by side."""
    names = list(metrics)
    rows: list[tuple[str, list[str]]] = []

    def fmt(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}" if math.isfinite(v) else str(v)
        return str(v)

    rows.append(("method / backend", [f"{m['method']} / {m['backend']}" for m in metrics.values()]))
    rows.append(("steps", [fmt(m["steps"]) for m in metrics.values()]))
    rows.append(("failures", [fmt(m["failures"]) for m in metrics.values()]))
    for key in ("max", "mean", "final"):
        rows.append((f"pose error {key}", [fmt(m["pose_error"][key]) for m in metrics.values()]))
    signals = sorted({s for m in metrics.values() for s in m["signals"]})
    for s in signals:
        for key in ("min", "max", "final"):
            rows.append(
                (f"{s} {key}", [fmt(m["signals"].get(s, {}).get(key)) for m in metrics.values()])
            )
    levels = sorted({lv for m in metrics.values() for lv in m["residuals"]})
    for lv in levels:
        rows.append(
            (f"residual max: {lv}", [fmt(m["residuals"].get(lv)) for m in metrics.values()])
        )
    rows.append(
        ("step median (us)", [fmt(m["timing"]["step_median_us"]) for m in metrics.values()])
    )
    rows.append(("step p95 (us)", [fmt(m["timing"]["step_p95_us"]) for m in metrics.values()]))
    rows.append(("total (s)", [fmt(m["timing"]["total_s"]) for m in metrics.values()]))
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines += [f"| {label} | " + " | ".join(vals) + " |" for label, vals in rows]
    return "\n".join(lines) + "\n"


def cmd_inspect(args: argparse.Namespace) -> int:
    from dexik.config.build import load_experiment

    exp = load_experiment(args.config, overrides=args.set or (), figures=False)
    model = exp.model
    c: dict[str, Any] = model.classify(exp.x0).as_dict()
    c["closure_residual"] = (
        float(np.max(np.abs(model.closure_residuals(exp.x0)))) if model.n_contacts > 1 else 0.0
    )
    c["planar"] = model.planar
    c["variable_names"] = model.variable_names
    c["levels"] = [
        {"name": name, "tasks": [t.name for t in level]}
        for name, level in zip(exp.controller.level_names, exp.controller.levels, strict=True)
    ]
    if args.json:
        print(json.dumps(c, indent=2))
        return 0
    print(
        f"{exp.name}: {'planar' if model.planar else 'spatial'} grasp, {model.n_contacts} contacts"
    )
    print(f"  joints              {c['joints']}")
    print(f"  contact variables   {c['contact_variables']}")
    print(f"  variables           {c['variables']}")
    print(f"  closure constraints {c['closure_constraints']}")
    print(f"  dof                 {c['dof']}")
    print(
        f"  redundant           {c['redundant']} (extended fingers with a null space: {c['redundant_fingers']})"
    )
    print(f"  indeterminate       {c['indeterminate']}")
    print(_mobility_lines(model.classify(exp.x0)))
    print(f"  closure residual    {c['closure_residual']:.3g}")
    for name, level in zip(exp.controller.level_names, exp.controller.levels, strict=True):
        print(f"  level {name}: {', '.join(t.name for t in level)}")
    return 0


def _mobility_lines(cls: Any) -> str:
    """``inspect``: object mobility, the twists the grasp cannot produce, the indeterminate ones."""
    from dexik.diagnostics import describe_direction

    U, D = cls.unproducible_directions, cls.indeterminate_directions
    cannot = ", ".join(describe_direction(U[:, k]) for k in range(U.shape[1])) or "none"
    loose = ", ".join(describe_direction(D[:, k]) for k in range(D.shape[1])) or "none"
    m = cls.object_mobility + U.shape[1]
    return (
        f"  object mobility     {cls.object_mobility} of {m} (cannot produce: {cannot})\n"
        f"  indeterminate dirs  {loose}"
    )


def cmd_plot(args: argparse.Namespace) -> int:
    import dexik.plots as plots
    from dexik.config.build import load_experiment
    from dexik.experiment import read_timeseries

    run = Path(args.run_dir)
    resolved = run / "config.resolved.yaml"
    if not resolved.exists():
        raise ConfigError(
            f"{run}: no config.resolved.yaml; expected a folder written by 'dexik run'"
        )
    exp = load_experiment(resolved)
    history = read_timeseries(run / "timeseries.csv", exp.model.variable_names)
    selection = plots.FigureSelection.from_resolved(exp.resolved)
    files = plots.plot_run(
        history,
        exp.model,
        run,
        trajectory=exp.trajectory,
        gain_laws=plots.gain_laws_from_tasks(exp.controller.tasks) or None,
        gif=not args.no_gif,
        object_outline=selection.outline,
        signal_figures=selection.signal_figures,
    )
    print(f"{len(files)} figures -> {run}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from dexik.config.reference import json_schema

    print(json.dumps(json_schema(), indent=2))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from dexik.bench import full_config, quick_config, run_and_write

    config = quick_config() if args.quick else full_config()
    config.configs = args.configs
    results, files = run_and_write(
        config, Path(args.out), progress=lambda msg: log.info("bench: %s", msg)
    )
    for t in results["targets"]:
        met = {True: "met", False: "MISSED", None: "not measured"}[t["met"]]
        value = "-" if t["measured"] is None else f"{t['measured']:.3g}"
        print(f"{t['target']}: {value} (limit {t['limit']:g} {t['unit']}) {met}")
    print(f"bench ({config.mode}, {results['wall_s']:.1f} s) -> {files[0].parent}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``dexik sweep STUDY.yaml --out DIR``: a parameter study on Dask (see dexik.study)."""
    if args.schema:
        from dexik.study.spec import json_schema

        print(json.dumps(json_schema(), indent=2))
        return 0
    from dexik.study.report import write_report

    if args.report is not None:
        report = write_report(Path(args.report))
        print(f"report -> {report}")
        return 0
    if args.study is None or args.out is None:
        raise ConfigError("sweep: give STUDY.yaml and --out DIR (or --report DIR, or --schema)")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"sweep: --workers must be >= 1, found {args.workers}")
    from dexik.study.loading import load_study
    from dexik.study.runner import run_study

    located = load_study(args.study)
    done = run_study(
        located,
        Path(args.out),
        workers=args.workers,
        scheduler=args.scheduler,
        retry=args.retry,
        first=args.first,
        announce=lambda msg: print(msg, flush=True),
    )
    counts = ", ".join(f"{v} {k}" for k, v in sorted(done.statuses.items()))
    print(
        f"{done.cases} cases ({done.computed} run, {done.skipped} recorded before): {counts}; "
        f"{done.wall_s:.1f} s -> {done.out / 'results.csv'}"
    )
    if not args.no_report:
        print(f"report -> {write_report(done.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dexik", description="Task-priority IK for multi-fingered manipulation"
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log what happens")
    p.add_argument("--version", action="version", version=f"dexik {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def add_set(sp: argparse.ArgumentParser) -> None:
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override a config value (repeatable)",
        )

    r = sub.add_parser("run", help="run one configuration and write its results")
    r.add_argument("config", help="the YAML configuration file")
    r.add_argument("--out", help="output folder (default runs/<name>)")
    r.add_argument("--no-figures", action="store_true", help="write no figures (faster)")
    add_set(r)
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("compare", help="run several configurations and overlay them")
    c.add_argument("configs", nargs="+", help="the YAML configuration files, overlaid in order")
    c.add_argument("--out", required=True, help="output folder: one run folder per config")
    c.add_argument("--no-figures", action="store_true", help="write no figures (faster)")
    c.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="run at most N configurations at once, in child processes (default: one per "
        "core, at most one per configuration; 1: one after the other in this process)",
    )
    add_set(c)
    c.set_defaults(func=cmd_compare)
    i = sub.add_parser("inspect", help="counts and grasp classification at the initial state")
    i.add_argument("config", help="the YAML configuration file")
    i.add_argument("--json", action="store_true", help="print the report as JSON")
    add_set(i)
    i.set_defaults(func=cmd_inspect)
    pl = sub.add_parser("plot", help="redraw the figures of a run folder")
    pl.add_argument("run_dir", help="a run folder written by dexik run")
    pl.add_argument("--no-gif", action="store_true", help="skip the animation motion.gif")
    pl.set_defaults(func=cmd_plot)
    b = sub.add_parser("bench", help="solver benchmarks: speed, accuracy, failures")
    b.add_argument("--quick", action="store_true", help="a short run (under a minute)")
    b.add_argument("--out", default=str(Path("runs") / "bench"), help="output folder")
    b.add_argument(
        "--configs",
        default="configs",
        help="folder of the case study's bar_*.yaml (skipped where absent; default: configs)",
    )
    b.set_defaults(func=cmd_bench)
    sw = sub.add_parser("sweep", help="a parameter study on Dask: every case of STUDY.yaml")
    sw.add_argument("study", nargs="?", help="study file (base, set, grid, random)")
    sw.add_argument("--out", help="output folder: results.csv, report.md (reruns resume)")
    sw.add_argument("--workers", type=int, help="worker processes of the local cluster (2)")
    sw.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    sw.add_argument("--retry", action="store_true", help="rerun recorded cases that were not ok")
    sw.add_argument(
        "--first", type=int, metavar="N", help="run only the first N cases (a rerun resumes)"
    )
    sw.add_argument("--no-report", action="store_true", help="do not write report.md")
    sw.add_argument("--report", metavar="DIR", help="only (re)write DIR/report.md")
    sw.add_argument("--schema", action="store_true", help="print the study file's JSON Schema")
    sw.set_defaults(func=cmd_sweep)
    s = sub.add_parser("schema", help="print the configuration's JSON Schema")
    s.set_defaults(func=cmd_schema)
    # -v is also accepted after the subcommand (dexik run CONFIG -v)
    for sp in sub.choices.values():
        sp.add_argument(
            "-v",
            "--verbose",
            action="store_true",
            default=argparse.SUPPRESS,
            help="log what happens",
        )
    return p


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so that flushing it at exit cannot fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a file (captured, replaced)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"dexik: {exc}", file=sys.stderr)
        return 2
    except DexikError as exc:
        print(f"dexik: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("dexik: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (dexik schema | head): stop quietly, as cat does
        _silence_stdout()
        return 141  # 128 + SIGPIPE, what a shell reports for a writer killed by the closed pipe
    except OSError as exc:
        print(f"dexik: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a defect: one line, the traceback only on request
        if args.verbose:
            raise
        print(
            f"dexik: internal error: {type(exc).__name__}: {exc} (a bug: please report it; "
            "-v shows the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
