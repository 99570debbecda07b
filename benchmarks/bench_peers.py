"""Peer benchmark: Allegro hand, fingertip position tasks + posture: dexik, pink, mink, PlaCo.

Every solver runs the same closed loop from the same start ``q0`` for ``--steps`` steps of
``dt``: four fingertip position tasks (targets: the tips at another configuration ``q_t``, so
they are reachable), a posture task towards ``q0`` and the joint position limits as hard
inequalities, then ``q <- q + dt * qdot``. Per step we time the whole step (kinematics,
Jacobians, QP build and solve), end to end, with ``time.perf_counter``.

- pink (Pinocchio): ``FrameTask`` (position cost 1, orientation cost 0), ``PostureTask``
  (cost ``w``), ``ConfigurationLimit`` (pink's default), ``solve_ik(..., solver="daqp")``.
- mink (MuJoCo): the same on an MJCF compiled by MuJoCo from the URDF (meshes stripped,
  ``fusestatic="false"`` so the tip links survive), ``ConfigurationLimit``, ``solver="daqp"``.
- dexik, weighted: level 0 the limits (position velocity damper with gain 0.5 as pink's
  ``ConfigurationLimit``, intersected with the URDF velocity limits as pink's default
  ``VelocityLimit``), level 1
  fingertips and posture weighted ``w`` in one level.
- PlaCo (Rhoban, C++): the strict problem with its hard and soft priorities, see
  :func:`placo_runner`; in the same process as the others (``pip install placo`` beside the
  ``[peers]`` extra; not part of it: placo 0.10 pins ``pin==3.8.0`` and moves numpy and urdfdom
  with it, which replaces the Pinocchio 4 that the URDF cross-checks run against).
- dexik, hierarchy: level 0 limits, level 1 fingertips, level 2 posture (strict priorities),
  ``HqpSolver("default")`` (DAQP native), and the same by ``HqpSolver("daqp-hierarchical")``
  (one DAQP call for the whole hierarchy).
- dexik, compiled step (:func:`compiled_runner`): the same problems stated with the public API
  (a :class:`~dexik.FreeHandModel`, :class:`~dexik.FramePositionTask` per tip,
  :class:`~dexik.PostureTask`, :class:`~dexik.JointLimitTask` dampers of gain 0.5 and a
  :class:`~dexik.RateBoundsTask` of the URDF velocity limits, ``dexik.Controller(...,
  engine="compiled")``) and stepped by ``dexik.solve_ik``: model, rows, the certified cascade
  and the reports in one C++ call (:mod:`dexik.solvers.freehand_compiled`).

The fingertip task is the velocity ``J_p qdot = (g / dt) e`` with ``e = p_target - p`` and
``g`` = 1 (pink and mink's ``gain = 1``: their ``solve_ik`` minimizes ``||J dq + g e||`` with
``dq = qdot dt``), so all four drive the same error dynamics. A pink/mink task cost ``c``
multiplies the residual, i.e. weighs its square by ``c^2``, while dexik's ``TaskRows.weight``
weighs the squared residual: the posture task has cost ``w`` in pink and mink and weight ``w^2``
in dexik, which makes the weighted objectives the same (up to pink's and mink's own small
damping). The strict hierarchy resolves the tips first and the posture only in their null
space, so its tip error goes to zero where the weighted level trades a little of it for posture.
The weighted fixed points still differ (dexik 2.7e-3 m, pink and mink 1.7e-3 m, the default
run): pink's and mink's ``FrameTask`` error is the SE(3) logarithm of ``T_target^-1 T``, whose
translation part is ``V(theta)^-1 (p - p_target)`` rotated into the frame, coupled with the
orientation error even with orientation cost 0, not the Euclidean ``p_target - p`` (dexik's
weighted level is exactly stationary for the Euclidean objective).

Run: ``python benchmarks/bench_peers.py --steps 200 --out benchmarks/PEERS.md``
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import statistics
import time
from collections.abc import Callable
from importlib.metadata import distribution, version
from pathlib import Path
from typing import Any

import numpy as np

from dexik.kinematics.urdf import load_urdf
from dexik.solvers.hqp import HqpSolver
from dexik.tasks.rows import LevelRows, TaskRows

TIPS = ["link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"]
URDF = "allegro_hand_description/urdf/allegro_right_hand.urdf"
LIMIT_GAIN = 0.5
#: PlaCo's posture weight against the tips' 1: its nearest to dexik's strict tips > posture
POSTURE_PLACO = 1e-6


def allegro_urdf() -> Path:
    root = distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data")
    return Path(str(root)) / "robots" / URDF


class Problem:
    """Start, targets and limits shared by every solver (dexik's kinematics give the targets)."""

    def __init__(self, dt: float, posture_weight: float) -> None:
        self.path = allegro_urdf()
        self.hand = load_urdf(self.path, fingertips=TIPS)
        self.names = self.hand.joint_names
        lo, hi = self.hand.lower_limits, self.hand.upper_limits
        self.lo, self.hi = lo, hi
        self.q0 = lo + 0.3 * (hi - lo)
        q_t = lo + 0.6 * (hi - lo)
        kin = self.hand.forward(q_t)
        self.targets = {t: kin.frame_transforms[t][:3, 3].copy() for t in TIPS}
        self.dt = dt
        self.w = posture_weight

    def tip_error(self, positions: dict[str, np.ndarray]) -> float:
        """Root-sum-square of the four fingertip position errors (m)."""
        return math.sqrt(sum(float(np.sum((self.targets[t] - positions[t]) ** 2)) for t in TIPS))

    def error_of(self, q_by_name: dict[str, float]) -> float:
        q = np.array([q_by_name[n] for n in self.names])
        kin = self.hand.forward(q)
        return self.tip_error({t: kin.frame_transforms[t][:3, 3] for t in TIPS})


# -- dexik --------------------------------------------------------------------------------------
def dexik_runner(
    pb: Problem, *, hierarchy: bool, backend: str = "default"
) -> Callable[[], dict[str, float]]:
    hand, dt, n = pb.hand, pb.dt, pb.hand.n_joints
    solver = HqpSolver(backend)
    q = pb.q0.copy()
    eye = np.eye(n)
    vmax = np.array([j.velocity_limit for j in hand.joints])
    target = np.concatenate([pb.targets[t] for t in TIPS])

    def step() -> dict[str, float]:
        nonlocal q
        kin = hand.forward(q)
        J = hand.frame_jacobians(TIPS, kin)[:, :3, :].reshape(-1, n)
        p = np.concatenate([kin.frame_transforms[t][:3, 3] for t in TIPS])
        # the hot-path constructor dexik's own tasks use in the control loop (shapes hold by
        # construction; the solver still screens every array for NaN/inf)
        tips = TaskRows.trusted("tips", J, feedback=(target - p) / dt)
        posture = TaskRows.trusted("posture", eye, feedback=(pb.q0 - q) / dt, weight=pb.w**2)
        limits = TaskRows.trusted(
            "limits",
            eye,
            "inequality",
            lower=np.maximum(LIMIT_GAIN * (pb.lo - q) / dt, -vmax),
            upper=np.minimum(LIMIT_GAIN * (pb.hi - q) / dt, vmax),
        )
        levels = [LevelRows((limits,), "limits")]
        if hierarchy:
            levels += [LevelRows((tips,), "tips"), LevelRows((posture,), "posture")]
        else:
            levels += [LevelRows((tips, posture), "weighted")]
        qdot = solver.solve(levels).velocity
        q = q + dt * qdot
        return dict(zip(pb.names, q.tolist(), strict=True))

    return step


def compiled_runner(pb: Problem, *, hierarchy: bool) -> Callable[[], dict[str, float]]:
    """dexik's public API on the compiled step: the tasks as a user writes them, stepped by
    ``dexik.solve_ik`` (see the module docstring); the limits are one damper per joint plus the
    velocity limits (32 rows where :func:`dexik_runner` intersects them into 16: the same set)."""
    import dexik

    hand, dt = pb.hand, pb.dt
    model = dexik.FreeHandModel(hand)
    tips = [dexik.FramePositionTask(t, pb.targets[t], gain=1.0 / dt) for t in TIPS]
    posture = dexik.PostureTask(
        hand.joint_names, reference=pb.q0, gain=1.0 / dt, weight=1.0 if hierarchy else pb.w**2
    )
    limits: list[Any] = [
        dexik.JointLimitTask(
            j.name,
            mode="bound",
            lower=j.lower,
            upper=j.upper,
            gamma=LIMIT_GAIN,
            name=f"lim_{j.name}",
        )
        for j in hand.joints
    ]
    limits.append(
        dexik.RateBoundsTask(
            limit=math.inf, per_variable={j.name: j.velocity_limit for j in hand.joints}
        )
    )
    levels = [limits, tips, [posture]] if hierarchy else [limits, [*tips, posture]]
    controller = dexik.Controller(model, levels, dexik.make_resolver("hqp"), engine="compiled")
    q = pb.q0.copy()

    def step() -> dict[str, float]:
        nonlocal q
        q = q + dt * dexik.solve_ik(controller, q, dt=dt).velocity
        return dict(zip(pb.names, q.tolist(), strict=True))

    return step


# -- pink ---------------------------------------------------------------------------------------
def pink_runner(pb: Problem) -> Callable[[], dict[str, float]]:
    import pink
    import pinocchio as pin
    from pink.tasks import FrameTask, PostureTask

    model = pin.buildModelFromUrdf(str(pb.path))
    data = model.createData()
    idx = [model.joints[model.getJointId(n)].idx_q for n in pb.names]
    q = np.zeros(model.nq)
    q[idx] = pb.q0
    config = pink.Configuration(model, data, q)
    tasks: list[Any] = []
    for t in TIPS:
        task = FrameTask(t, position_cost=1.0, orientation_cost=0.0, gain=1.0)
        task.set_target(pin.SE3(np.eye(3), pb.targets[t]))
        tasks.append(task)
    posture = PostureTask(cost=pb.w)
    posture.set_target(q.copy())
    tasks.append(posture)

    def step() -> dict[str, float]:
        v = pink.solve_ik(config, tasks, pb.dt, solver="daqp")
        config.integrate_inplace(v, pb.dt)
        return {n: float(config.q[i]) for n, i in zip(pb.names, idx, strict=True)}

    return step


# -- mink ---------------------------------------------------------------------------------------
def allegro_mjcf_model(path: Path) -> object:
    """MuJoCo model compiled from the URDF: meshes stripped, fixed tip links kept as bodies."""
    import mujoco

    text = path.read_text()
    text = re.sub(r"<visual>.*?</visual>|<collision>.*?</collision>", "", text, flags=re.S)
    text = text.replace(
        "</robot>",
        '<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true"/>'
        "</mujoco></robot>",
    )
    return mujoco.MjModel.from_xml_string(text)


def mink_runner(pb: Problem) -> Callable[[], dict[str, float]]:
    import mink

    model = allegro_mjcf_model(pb.path)
    adr = [int(model.joint(n).qposadr[0]) for n in pb.names]  # type: ignore[attr-defined]
    q = np.zeros(model.nq)  # type: ignore[attr-defined]
    q[adr] = pb.q0
    config = mink.Configuration(model, q)
    tasks: list[Any] = []
    for t in TIPS:
        task = mink.FrameTask(
            t, "body", position_cost=1.0, orientation_cost=0.0, gain=1.0, lm_damping=0.0
        )
        task.set_target(mink.SE3.from_translation(pb.targets[t]))
        tasks.append(task)
    posture = mink.PostureTask(model, cost=pb.w)
    posture.set_target(q.copy())
    tasks.append(posture)
    limits = [mink.ConfigurationLimit(model)]

    def step() -> dict[str, float]:
        v = mink.solve_ik(config, tasks, pb.dt, solver="daqp", limits=limits)
        config.integrate_inplace(v, pb.dt)
        return {n: float(config.q[a]) for n, a in zip(pb.names, adr, strict=True)}

    return step


# -- PlaCo -------------------------------------------------------------------------------------
def placo_runner(pb: Problem) -> Callable[[], dict[str, float]]:
    """PlaCo's KinematicsSolver on the strict problem as PlaCo can state it: joint position and
    velocity limits as its built-in hard constraints, the four fingertip position tasks and the
    posture ``"soft"`` with weights 1 and ``POSTURE_PLACO`` (PlaCo has two priorities, hard and
    soft; the tips as ``"hard"`` equalities make the first steps infeasible under the velocity
    limits, where dexik relaxes its tip level). PlaCo solves for ``dq = qdot dt`` with the tip
    error as the target (gain 1, as dexik's ``(g / dt) e``); its position limits hold ``q + dq``
    inside the limits (dexik: a damper of gain 0.5)."""
    import placo

    text = re.sub(
        r"<visual>.*?</visual>|<collision>.*?</collision>", "", pb.path.read_text(), flags=re.S
    )
    robot = placo.RobotWrapper(str(pb.path.parent), placo.Flags.ignore_collisions, text)
    for name, value in zip(pb.names, pb.q0.tolist(), strict=True):
        robot.set_joint(name, value)
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(True)
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(True)
    solver.dt = pb.dt
    for t in TIPS:
        solver.add_position_task(t, pb.targets[t]).configure(t, "soft", 1.0)
    posture = solver.add_joints_task()
    posture.set_joints(dict(zip(pb.names, pb.q0.tolist(), strict=True)))
    posture.configure("posture", "soft", POSTURE_PLACO)

    def step() -> dict[str, float]:
        solver.solve(True)
        robot.update_kinematics()
        return {n: float(robot.get_joint(n)) for n in pb.names}

    return step


def run(pb: Problem, make: Callable[[], Callable[[], dict[str, float]]], steps: int) -> dict:
    """One closed loop of ``steps`` steps from q0: the step times and the tip errors."""
    step = make()
    times: list[float] = []
    errors: list[float] = []
    for _ in range(steps):
        t0 = time.perf_counter()
        q = step()
        times.append(time.perf_counter() - t0)
        errors.append(pb.error_of(q))
    return {
        "times": times,
        "median_us": 1e6 * statistics.median(times),
        "err_10": errors[min(9, steps - 1)],
        "err_final": errors[-1],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--dt", type=float, default=0.01)
    parser.add_argument("--posture-weight", type=float, default=1e-2)
    parser.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="closed loops per solver, interleaved across the solvers (times pooled)",
    )
    parser.add_argument("--out", type=Path, default=None, help="write a Markdown report here")
    args = parser.parse_args(argv)
    pb = Problem(args.dt, args.posture_weight)
    runs: dict[str, Callable[[], Callable[[], dict[str, float]]]] = {
        "dexik, one weighted level (+ hard limits)": lambda: dexik_runner(pb, hierarchy=False),
        "dexik, strict hierarchy tips > posture (+ hard limits)": lambda: dexik_runner(
            pb, hierarchy=True
        ),
        "dexik, strict hierarchy, DAQP hierarchical mode": lambda: dexik_runner(
            pb, hierarchy=True, backend="daqp-hierarchical"
        ),
        "dexik compiled step, one weighted level (+ hard limits)": lambda: compiled_runner(
            pb, hierarchy=False
        ),
        "dexik compiled step, strict limits > tips > posture": lambda: compiled_runner(
            pb, hierarchy=True
        ),
        "pink (daqp)": lambda: pink_runner(pb),
        "mink (daqp)": lambda: mink_runner(pb),
        "PlaCo, limits (hard) > tips (soft, 1) + posture (soft, 1e-6)": lambda: placo_runner(pb),
    }
    from baseline import d_median_us  # benchmarks/baseline.py: D, the project's speed baseline

    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    d_before = d_median_us()
    results: dict[str, dict | str] = {}
    for _ in range(max(1, args.repeats)):  # interleaved: load changes hit every solver alike
        for label, make in runs.items():
            if isinstance(results.get(label), str):
                continue
            try:
                r = run(pb, make, args.steps)
            except ImportError as exc:
                results[label] = f"skipped: {exc}"
                continue
            prev = results.get(label)
            if isinstance(prev, dict):
                prev["times"] += r["times"]
            else:
                results[label] = r
    d_us = 0.5 * (d_before + d_median_us())
    load_after = os.getloadavg() if hasattr(os, "getloadavg") else None
    load = (
        f"; load average (1, 5, 15 min) {load_before[0]:.2f}, {load_before[1]:.2f}, "
        f"{load_before[2]:.2f} before the run, {load_after[0]:.2f}, {load_after[1]:.2f}, "
        f"{load_after[2]:.2f} after"
        if load_before and load_after
        else ""
    )
    pink = results.get("pink (daqp)")
    pink_us = 1e6 * statistics.median(pink["times"]) if isinstance(pink, dict) else None
    placo_run = next(
        (r for k, r in results.items() if k.startswith("PlaCo") and isinstance(r, dict)), None
    )
    placo_us = 1e6 * statistics.median(placo_run["times"]) if placo_run else None
    for r in results.values():
        if isinstance(r, dict):
            r["vs_placo"] = 1e6 * statistics.median(r["times"]) / placo_us if placo_us else None
            r["median_us"] = 1e6 * statistics.median(r["times"])
            r["p95_us"] = 1e6 * statistics.quantiles(r["times"], n=20)[-1]
            r["vs_pink"] = r["median_us"] / pink_us if pink_us else None
            r["vs_d"] = r["median_us"] / d_us
    versions = []
    for pkg in ("dexik", "pin", "pin-pink", "mink", "mujoco", "placo", "daqp", "numpy"):
        try:
            versions.append(f"{pkg} {version(pkg)}")
        except Exception:
            versions.append(f"{pkg} (absent)")
    lines = [
        "| solver | median time / step (µs) | p95 (µs) | time / pink's | time / PlaCo's | time / D "
        f"| tip error after 10 steps (m) | tip error after {args.steps} steps (m) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for label, r in results.items():
        if isinstance(r, str):
            lines.append(f"| {label} | {r} | | | | | | |")
        else:
            ratio = "" if r["vs_pink"] is None else f"{r['vs_pink']:.2f}"
            to_placo = "" if r["vs_placo"] is None else f"{r['vs_placo']:.2f}"
            lines.append(
                f"| {label} | {r['median_us']:.0f} | {r['p95_us']:.0f} | {ratio} | {to_placo} | "
                f"{r['vs_d']:.2f} | {r['err_10']:.3e} | {r['err_final']:.3e} |"
            )
    table = "\n".join(lines)
    report = "\n".join(
        [
            "# Peer benchmark: Allegro hand, four fingertips + posture",
            "",
            "Generated by `python benchmarks/bench_peers.py "
            f"--steps {args.steps} --dt {args.dt} --posture-weight {args.posture_weight} "
            f"--repeats {args.repeats}" + (f" --out {args.out}`" if args.out else "`"),
            "(needs `pip install -e '.[peers]'`, and `pip install placo` for PlaCo, which pins",
            "pin==3.8.0). See the script's docstring for the setup:",
            f"{args.steps} closed-loop steps of dt = {args.dt} s from q0 = lo + 0.3 (hi - lo)",
            "towards the fingertips at lo + 0.6 (hi - lo); posture weight/cost "
            f"{args.posture_weight}; joint limits hard everywhere. Time is the whole step",
            "(kinematics, Jacobians, QP), median over the steps of every closed loop (the loops of",
            "all solvers interleaved, so that load changes hit them alike), and its ratio to",
            "pink's and PlaCo's medians in the same process; error is the root-sum-square of",
            "the four fingertip position errors, evaluated with dexik's kinematics for all solvers.",
            "PlaCo has two priorities (hard, soft): its nearest statement of the strict problem is",
            "the limits hard and the tips and posture soft, weights 1 and 1e-6 (the tips as hard",
            "equalities are infeasible in the first steps under the velocity limits, where dexik",
            "relaxes its tip level); its position limits hold q + dq inside the bounds where dexik",
            "uses a damper of gain 0.5, so its tip errors differ from dexik's strict ones.",
            'The "dexik compiled step" rows state the same problems with dexik\'s public API',
            "(FreeHandModel, FramePositionTask, PostureTask, JointLimitTask, RateBoundsTask,",
            "Controller(engine='compiled'), solve_ik): kinematics, task rows, the certified",
            "cascade and the reports in one C++ call per step. D (benchmarks/baseline.py, the",
            f"project's speed baseline) timed in the same process before and after: {d_us:.0f} µs.",
            "",
            table,
            "",
            f"Machine: {platform.processor() or platform.machine()}, Python "
            f"{platform.python_version()}, shared 2-core machine (timings are indicative)"
            f"{load}.",
            "Versions: " + ", ".join(versions) + ".",
            "",
        ]
    )
    if args.out is not None:
        args.out.write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
