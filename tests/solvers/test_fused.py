"""The fused control step (dexik.solvers.fused, src/cpp/step_plan.cpp) against the Python path.

The reference is :meth:`Controller.step` with ``engine="python"`` and the same resolver: the
task rows from the Python task classes, the model from the Python evaluator, the resolution by
the same solver object (for HQP the certified cascade of the compiled core, which
:class:`CompiledHqpSolver` calls with the Python rows; for CLIK ``ClikSolver``'s fast path).
Velocities, reports, statuses and the recorded columns must agree (1e-10).
"""

from __future__ import annotations

import copy
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from case_study import bar_experiment
from dexik.exceptions import ModelError
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.surface import PlanarCircle, PlanarLine
from dexik.simulate import Controller, simulate
from dexik.solvers import compiled
from dexik.solvers.compiled import CompiledHqpSolver
from dexik.solvers.fused import FusedStepResult
from dexik.solvers.hqp import HqpSolver
from dexik.solvers.nullspace import ClikSolver
from dexik.tasks.activation import Constant, Ramp, Saturating, SmoothStep, Threshold
from dexik.tasks.centering import CenteringTask
from dexik.tasks.contact_patch import ContactPatchTask
from dexik.tasks.custom import CustomTask
from dexik.tasks.distance import ContactDistanceTask
from dexik.tasks.joint_limit import JointLimitTask
from dexik.tasks.object_pose import ObjectPoseTask
from dexik.tasks.posture import PostureTask
from dexik.tasks.rate_bounds import RateBoundsTask
from dexik.tasks.regularization import RegularizationTask
from dexik.trajectory import Line, Pause, Trajectory
from kin_helpers import planar_surfaces, random_grasp
from step_compare import assert_same_step as _assert_same_step
from step_compare import python_twin

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")


# --------------------------------------------------------------------------------------------
# the case study, closed loop


@pytest.mark.parametrize("variant", ["hqp", "clik_secondary"])
def test_case_study_closed_loop_equals_python_path(variant: str) -> None:
    runs = {}
    for engine in ("auto", "python"):
        exp = bar_experiment(variant)
        exp.controller.engine = engine
        h = simulate(exp.controller, exp.x0, duration=3.0, dt=0.01, signals=exp.signals)
        assert h.failure is None
        runs[engine] = (exp, h)
    (exp_f, fused), (_, python) = runs["auto"], runs["python"]
    assert exp_f.controller.fused_reason == ""
    np.testing.assert_allclose(fused.states, python.states, rtol=0, atol=1e-9)
    assert fused.statuses == python.statuses
    assert fused.extra == python.extra
    for field in ("signals", "residuals", "gains", "tasks"):
        a, b = getattr(fused, field), getattr(python, field)
        assert list(a) == list(b), field  # the same columns, in the same order
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-11, err_msg=key)
    # step by step along the Python trajectory: one fused result per state, to 1e-10
    ctrl = exp_f.controller
    ref = python_twin(ctrl)
    for k in range(0, python.steps - 1, 7):
        x, t = python.states[k], float(python.time[k])
        a = ctrl.step(x, t, 0.01, commit=False).result
        b = ref.step(x, t, 0.01, commit=False).result
        assert isinstance(a, FusedStepResult) and a.info["engine"] == "fused"
        _assert_same_step(a, b)
        assert a.info["ranks"] == b.info["ranks"]


def test_case_study_hqp_fused_against_the_python_cascade() -> None:
    """Independent of the core's cascade: HqpSolver (DAQP, Python cascade) on the same states."""
    exp = bar_experiment("hqp")
    h = simulate(exp.controller, exp.x0, duration=2.0, dt=0.01)
    assert h.failure is None
    ref = Controller(
        exp.controller.model,
        exp.controller.levels,
        HqpSolver(),
        level_names=exp.controller.level_names,
    )
    worst = 0.0
    for k in range(0, h.steps - 1, 5):
        x, t = h.states[k], float(h.time[k])
        a = exp.controller.step(x, t, 0.01, commit=False).result
        b = ref.step(x, t, 0.01, commit=False).result
        worst = max(worst, float(np.abs(a.velocity - b.velocity).max()))
        assert a.status == b.status
    assert worst <= 1e-8, worst


def test_rk4_and_the_recorded_rows() -> None:
    exp = bar_experiment("hqp")
    ref = python_twin(exp.controller)
    a = simulate(exp.controller, exp.x0, duration=0.2, dt=0.01, integrator="rk4")
    b = simulate(ref, exp.x0, duration=0.2, dt=0.01, integrator="rk4")
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-10)
    # the lazily rebuilt rows and context equal the Python path's
    x = a.states[5]
    out_f = exp.controller.step(x, 0.05, 0.01, commit=False)
    out_p = ref.step(x, 0.05, 0.01, commit=False)
    for lf, lp in zip(out_f.levels, out_p.levels, strict=True):
        assert lf.name == lp.name
        for tf, tp in zip(lf.tasks, lp.tasks, strict=True):
            assert (tf.name, tf.kind, tf.active, tf.weight) == (
                tp.name,
                tp.kind,
                tp.active,
                tp.weight,
            )
            np.testing.assert_allclose(tf.J, tp.J, rtol=0, atol=1e-12)
            if tf.kind == "equality":
                np.testing.assert_allclose(tf.target, tp.target, rtol=1e-12, atol=1e-12)
            else:
                np.testing.assert_array_equal(tf.lower_or_inf(), tp.lower_or_inf())
                np.testing.assert_array_equal(tf.upper_or_inf(), tp.upper_or_inf())
            assert tf.gain == pytest.approx(tp.gain, rel=1e-12)
    np.testing.assert_allclose(out_f.context.x, x)


# --------------------------------------------------------------------------------------------
# random stacks of the covered task types on random planar grasps


def _trajectory(rng: np.random.Generator) -> Trajectory:
    start = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-3, 3)))
    end = (start[0] + float(rng.uniform(-0.5, 0.5)), start[1] + float(rng.uniform(-0.5, 0.5)))
    return Trajectory([Pause(0.2), Line(start[:2], end, 1.0, orientation=start[2])], start=start)


def _law(rng: np.random.Generator, start: float):
    kind = int(rng.integers(0, 4))
    scale = float(rng.choice([0.0, rng.uniform(0.5, 20.0)])) if kind else float(rng.uniform(0, 20))
    width = float(rng.uniform(0.05, 1.0))
    direction = str(rng.choice(["above", "below"]))
    if kind == 0:
        return Constant(scale)
    if kind == 1:
        return Ramp(scale, start=start, width=width, direction=direction)  # type: ignore[arg-type]
    if kind == 2:
        return SmoothStep(scale, start=start, width=width, direction=direction)  # type: ignore[arg-type]
    return Saturating(scale, width=width, start=float(rng.uniform(0, 0.2)))


def _function_kwargs(rng: np.random.Generator, value: float, hqp: bool, dim: int) -> dict:
    if hqp and rng.random() < 0.5:
        lo = value - float(rng.uniform(-0.05, 0.5))
        hi = value + float(rng.uniform(-0.05, 0.5))
        kw: dict = {"mode": "bound", "gamma": float(rng.uniform(0.1, 1.0))}
        which = rng.random()
        if which < 0.4:
            kw["lower"] = lo
        elif which < 0.8:
            kw["upper"] = hi
        else:
            kw["lower"], kw["upper"] = min(lo, hi), max(lo, hi)
        return kw
    ref = value + rng.normal(scale=0.3, size=dim if rng.random() < 0.5 else 1)
    kw = {
        "reference": ref if ref.size > 1 else float(ref[0]),
        "gain": _law(rng, value + float(rng.normal(scale=0.2))),
        "gain_input": str(rng.choice(["value", "abs", "error_norm"])),
        "weight": float(rng.choice([1.0, rng.uniform(0.1, 4.0)])),
    }
    if rng.random() < 0.25:
        on = value + float(rng.normal(scale=0.2))
        direction = str(rng.choice(["above", "below"]))
        off = on - 0.05 if direction == "above" else on + 0.05
        kw["threshold"] = Threshold(on, off, direction)  # type: ignore[arg-type]
    return kw


def random_stack(rng: np.random.Generator, model: GraspModel, x: np.ndarray, hqp: bool):
    names = model.variable_names
    sliding = [c.name for c in model.contacts if c.n_xi]
    pool = []
    k = 0

    def name() -> str:
        nonlocal k
        k += 1
        return f"t{k}"

    def var() -> str:
        return str(rng.choice(names))

    for _ in range(int(rng.integers(1, 6))):
        r = rng.random()
        j = int(rng.integers(0, len(names)))
        if r < 0.15:
            pool.append(
                JointLimitTask(names[j], name=name(), **_function_kwargs(rng, x[j], hqp, 1))
            )
        elif r < 0.3:
            chosen = list(dict.fromkeys(var() for _ in range(int(rng.integers(1, 4)))))
            value = float(np.mean([x[names.index(v)] for v in chosen]))
            pool.append(
                PostureTask(chosen, name=name(), **_function_kwargs(rng, value, hqp, len(chosen)))
            )
        elif r < 0.4 and len(sliding) >= 2:
            a, b = rng.choice(sliding, 2, replace=False)
            absolute = bool(rng.random() < 0.5)
            d = x[names.index(f"xi_{b}")] - x[names.index(f"xi_{a}")]
            pool.append(
                ContactDistanceTask(
                    str(a),
                    str(b),
                    absolute=absolute,
                    name=name(),
                    **_function_kwargs(rng, abs(d) if absolute else d, hqp, 1),
                )
            )
        elif r < 0.5 and sliding:
            chosen = [
                str(c)
                for c in rng.choice(sliding, int(rng.integers(1, len(sliding) + 1)), replace=False)
            ]
            about = [str(c.name) for c in model.contacts if rng.random() < 0.6] or [
                model.contacts[0].name
            ]
            pool.append(
                CenteringTask(
                    chosen, about, name=name(), **_function_kwargs(rng, 0.0, hqp, len(chosen))
                )
            )
        elif r < 0.6:
            pool.append(RegularizationTask(name=name(), weight=float(rng.uniform(0.1, 2.0))))
        elif r < 0.7 and hqp:
            per = {var(): float(rng.uniform(0.1, 1.0))} if rng.random() < 0.5 else {}
            pool.append(
                RateBoundsTask(
                    limit=float(rng.choice([rng.uniform(0.2, 2.0), math.inf])),
                    per_variable=per,
                    name=name(),
                )
            )
        elif r < 0.8 and hqp:
            pool.append(ContactPatchTask(name=name(), gamma=float(rng.uniform(0.1, 1.0))))
        else:
            pool.append(
                ObjectPoseTask(_trajectory(rng), gain=float(rng.uniform(0, 50)), name=name())
            )
    if not any(isinstance(t, ObjectPoseTask) for t in pool) and rng.random() < 0.7:
        pool.insert(
            0, ObjectPoseTask(_trajectory(rng), gain=float(rng.uniform(0, 50)), name=name())
        )
    poses = [t for t in pool if isinstance(t, ObjectPoseTask)]
    pool = [t for t in pool if not isinstance(t, ObjectPoseTask)] + poses[:1]
    rng.shuffle(pool)  # type: ignore[arg-type]
    levels: list[list] = []
    for task in pool:
        if levels and rng.random() < 0.35:
            levels[-1].append(task)
        else:
            levels.append([task])
    return levels


def _random_grasps(rng: np.random.Generator, count: int):
    surfaces = [s for s in planar_surfaces() if type(s) in (PlanarLine, PlanarCircle)]
    out = []
    for k in range(count):
        kinds = [
            str(rng.choice(["point", "hard", "soft", "point"]))
            for _ in range(int(rng.integers(1, 5)))
        ]
        model, x = random_grasp(
            rng, planar=True, surface=surfaces[k % len(surfaces)], kinds=kinds, shared=bool(k % 2)
        )
        # the Python path on the Python planar model (equal to the compiled one to 1e-12,
        # tests/kinematics/test_planar_compiled.py); the cascade keeps no round-off coupling
        # that could magnify their 1e-16 differences (test_cascade_roundoff.py)
        out.append((model, x))
    out.append((bar_experiment("hqp").controller.model, bar_experiment("hqp").x0))
    return out


@pytest.mark.parametrize("method", ["hqp", "clik-binary", "clik-continuous"])
def test_random_stacks_equal_python_path(method: str) -> None:
    rng = np.random.default_rng({"hqp": 31, "clik-binary": 32, "clik-continuous": 33}[method])
    hqp = method == "hqp"
    grasps = _random_grasps(rng, 40)
    trials = 1000 if hqp else 500
    fused_steps = declined = switched = 0
    reasons: list[str] = []
    for trial in range(trials):
        model, x0 = grasps[trial % len(grasps)]
        x = x0 + rng.normal(scale=0.2, size=x0.size)
        levels = random_stack(rng, model, x, hqp)
        solver = (
            CompiledHqpSolver()
            if hqp
            else ClikSolver("pinv", "augmented", activation=method.split("-")[1])
        )
        ctrl = Controller(model, levels, solver, engine="auto")
        ref = python_twin(ctrl)
        t, dt = float(rng.uniform(0, 1.5)), float(rng.choice([1e-3, 1e-2]))
        # both controllers share the task objects: the threshold states are set back before
        # the fused step and compared after it
        stateful = [
            task._threshold_state for task in ctrl.tasks if getattr(task, "_threshold_state", None)
        ]
        for commit in (False, True, True):
            before = [st.active for st in stateful]
            try:
                b = ref.step(x, t, dt, commit=commit).result
            except Exception as exc:  # the Python path raises: so must the fused controller
                with pytest.raises(type(exc)):
                    ctrl.step(x, t, dt, commit=commit)
                break
            after = [st.active for st in stateful]
            for st, v in zip(stateful, before, strict=True):
                st.active = v
            a = ctrl.step(x, t, dt, commit=commit).result
            assert [st.active for st in stateful] == after
            switched += after != before
            assert ctrl.fused_reason == "" or ctrl.fused_reason.startswith("step declined"), (
                ctrl.fused_reason
            )
            if isinstance(a, FusedStepResult):
                fused_steps += 1
                _assert_same_step(a, b)
            else:
                declined += 1
                reasons.append(f"trial {trial}: {ctrl.fused_reason}")
                _assert_same_step(a, b, tol=0.0)
            x = x + dt * b.velocity
            t += dt
    assert fused_steps >= 0.9 * trials * 2, (fused_steps, declined)
    # the core certifies (nearly) every step: 27 of 3000 were declined before its QP's rank
    # cutoff had an absolute floor (test_fused_declined.py), none since on this machine
    assert declined <= 3, reasons
    assert switched >= 10  # thresholds did switch within the trials


# --------------------------------------------------------------------------------------------
# stateful tasks, set_target, what is not covered


def _threshold_stack(model: GraspModel, x: np.ndarray) -> list[list]:
    q = model.variable_names[2]
    j = model.variable_names.index(q)
    task = JointLimitTask(
        q,
        name="a",
        reference=float(x[j]) - 0.2,
        gain=Ramp(5.0, start=x[j] - 0.3, width=0.2),
        threshold=Threshold(float(x[j]) + 0.01, float(x[j]) - 0.01),
    )
    post = PostureTask(
        [model.variable_names[0]],
        name="p",
        reference=0.3,
        gain=SmoothStep(4.0, start=0.0, width=1.0, direction="below"),
    )
    return [[ObjectPoseTask(_trajectory(np.random.default_rng(1)), gain=10.0)], [task], [post]]


def test_threshold_hysteresis_and_commit_false_as_python() -> None:
    exp = bar_experiment("hqp")
    model, x0 = exp.controller.model, exp.x0
    runs = []
    for engine in ("auto", "python"):
        levels = _threshold_stack(model, x0)
        ctrl = Controller(model, levels, ClikSolver("pinv", "augmented"), engine=engine)
        rng = np.random.default_rng(5)
        x = x0.copy()
        seen = []
        for k in range(60):
            jitter = x + rng.normal(scale=0.02, size=x.size)
            # an uncommitted evaluation (RK4 stage) must not advance the threshold
            ctrl.step(jitter, 0.01 * k, 0.01, commit=False)
            out = ctrl.step(x, 0.01 * k, 0.01)
            seen.append((out.result.velocity.copy(), levels[1][0]._threshold_state.active))
            x = x + 0.01 * out.result.velocity + np.eye(x.size)[2] * 0.002 * math.sin(k / 5)
        runs.append(seen)
        if engine == "auto":
            assert ctrl.fused_reason == ""
    flips = sum(runs[1][k][1] != runs[1][k + 1][1] for k in range(59))
    assert flips >= 2  # the threshold did switch on and off
    for (va, sa), (vb, sb) in zip(*runs, strict=True):
        assert sa == sb
        np.testing.assert_allclose(va, vb, rtol=0, atol=1e-10)


def test_set_target_and_rebinding_are_seen() -> None:
    exp = bar_experiment("hqp")
    model, x0 = exp.controller.model, exp.x0
    post = PostureTask([model.variable_names[0]], name="p", reference=0.0, gain=2.0)
    pose = ObjectPoseTask(_trajectory(np.random.default_rng(2)), gain=10.0)
    ctrl = Controller(model, [[pose], [post]], CompiledHqpSolver(), engine="auto")
    ref = python_twin(ctrl)
    for target in (0.0, 1.0, -0.5):
        post.set_target(target)
        a, b = ctrl.step(x0, 0.3, 0.01).result, ref.step(x0, 0.3, 0.01).result
        assert isinstance(a, FusedStepResult)
        _assert_same_step(a, b)
    pose.set_target(_trajectory(np.random.default_rng(3)))
    a, b = ctrl.step(x0, 0.7, 0.01).result, ref.step(x0, 0.7, 0.01).result
    _assert_same_step(a, b)
    post.gain = Constant(7.0)  # a new gain law
    a, b = ctrl.step(x0, 0.7, 0.01).result, ref.step(x0, 0.7, 0.01).result
    _assert_same_step(a, b)
    extra = JointLimitTask(model.variable_names[3], name="q", mode="bound", upper=0.0)
    for c in (ctrl, ref):  # a task added to a level: the stack is compiled again
        c.levels[1].append(extra)
    a, b = ctrl.step(x0, 0.7, 0.01).result, ref.step(x0, 0.7, 0.01).result
    assert isinstance(a, FusedStepResult) and [r.tasks for r in a.levels] == [
        r.tasks for r in b.levels
    ]
    _assert_same_step(a, b)


@pytest.mark.parametrize("config", ["configs/bar_hqp.yaml", "configs/sphere_hqp.yaml"])
def test_the_task_counters_stand_for_the_watched_attributes(config: str) -> None:
    """While no covered attribute is assigned on any task, ``changed()`` is one integer
    comparison; an assignment anywhere makes it compare the watched attributes again (an
    unrelated task or the same object: no rebuild); a watched attribute replaced: a rebuild."""
    from dexik.api import load
    from dexik.tasks import task as task_module

    exp = load(ROOT / config)
    ctrl = exp.controller
    ctrl.step(exp.x0, 0.0, exp.dt)
    step = ctrl._fused
    assert step is not None and step._counted and not step.changed()
    before = task_module.BUILD_GENERATION[0]
    other = PostureTask([ctrl.model.variable_names[0]], gain=1.0)  # of no stack here
    other.weight = 2.0
    watched = next(o for o, a, _ in step._watch if a == "weight")
    watched.gain = watched.gain  # the same object again
    assert task_module.BUILD_GENERATION[0] > before
    assert not step.changed()
    ctrl.step(exp.x0, 0.0, exp.dt)
    assert ctrl._fused is step
    watched.weight = 3.0
    assert step.changed()
    ctrl.step(exp.x0, 0.0, exp.dt)
    assert ctrl._fused is not step and not ctrl._fused.changed()
    step = ctrl._fused
    step._counted = False  # an attribute the counters do not cover: compared every step
    assert not step.changed()
    object.__setattr__(watched, "weight", 4.0)  # no counter moves
    assert step.changed()


def _user_tasks(model: GraspModel) -> list:
    """Python tasks the core does not evaluate: a tracked function with a threshold, a bound."""
    n = model.n_variables
    e0, e3 = np.eye(1, n, 0), np.eye(1, n, 3)
    track = CustomTask(
        "user_track",
        lambda ctx: (np.array([math.sin(ctx.x[0])]), math.cos(ctx.x[0]) * e0),
        reference=0.2,
        gain=Ramp(3.0, start=0.0, width=0.5, direction="below"),
        threshold=Threshold(-0.6, -0.5, "below"),
    )
    bound = CustomTask("user_bound", lambda ctx: (ctx.x[3:4].copy(), e3), mode="bound", upper=-1.5)
    return [track, bound]


@pytest.mark.parametrize("variant", ["hqp", "clik_secondary"])
def test_a_mixed_stack_takes_the_python_tasks_rows_from_python(variant: str) -> None:
    runs = []
    for engine in ("auto", "python"):
        exp = bar_experiment(variant)
        model = exp.controller.model
        user = _user_tasks(model)
        if variant == "clik_secondary":
            user = user[:1]  # CLIK: equalities only
        levels = [list(lv) for lv in exp.controller.levels] + [user]
        names = [*exp.controller.level_names, "user"]
        ctrl = Controller(model, levels, exp.controller.solver, level_names=names, engine=engine)
        h = simulate(ctrl, exp.x0, duration=1.0, dt=0.01, integrator="rk4")
        assert h.failure is None
        runs.append((ctrl, h))
    (ctrl, fused), (_, python) = runs
    assert ctrl.fused_reason == "" and ctrl._fused is not None and ctrl._fused._external
    np.testing.assert_allclose(fused.states, python.states, rtol=0, atol=1e-10)
    assert fused.statuses == python.statuses
    for field in ("residuals", "gains", "tasks"):
        a, b = getattr(fused, field), getattr(python, field)
        assert list(a) == list(b), field
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-11, err_msg=key)
    res = ctrl.step(fused.states[-1], 1.0, 0.01).result
    assert isinstance(res, FusedStepResult) and res.info["engine"] == "fused"


def test_what_the_fused_step_does_not_cover_keeps_the_python_path() -> None:
    exp = bar_experiment("hqp")
    model, x0 = exp.controller.model, exp.x0
    # an inequality under CLIK: the Python path raises, the fused controller as well
    ctrl = Controller(
        model,
        [[exp.controller.levels[1][0]], _user_tasks(model)[1:]],
        ClikSolver("pinv", "augmented"),
        engine="auto",
    )
    with pytest.raises(Exception, match="inequality"):
        ctrl.step(x0, 0.0, 0.01)
    assert "inequality" in ctrl.fused_reason
    # engine "python": never fused; other resolvers: the Python path with the reason
    python = Controller(model, exp.controller.levels, exp.controller.solver, engine="python")
    assert not isinstance(python.step(x0, 0.0, 0.01).result, FusedStepResult)
    osqp = Controller(model, exp.controller.levels, HqpSolver("osqp"), engine="auto")
    res = osqp.step(x0, 0.0, 0.01).result
    assert not isinstance(res, FusedStepResult)
    assert "osqp" in str(res.info["fused_failure"]) and res.info["engine"] == "python"
    # engine "compiled": neither compiled step covers it, an error (at once; a mixed stack,
    # whose Python rows the check needs, at the first step)
    with pytest.raises(ModelError, match=r"engine 'compiled'.*osqp"):
        Controller(model, exp.controller.levels, HqpSolver("osqp"), engine="compiled")
    user = CustomTask("user", lambda ctx: (ctx.x[:1].copy(), np.eye(1, model.n_variables)))
    mixed = [*exp.controller.levels, [user]]
    ctrl = Controller(model, mixed, HqpSolver("osqp"), engine="compiled")
    with pytest.raises(ModelError, match=r"engine 'compiled'.*osqp"):
        ctrl.step(x0, 0.0, 0.01)
    ctrl = Controller(model, mixed, exp.controller.solver, engine="compiled")
    assert isinstance(ctrl.step(x0, 0.0, 0.01).result, FusedStepResult)  # mixed: covered


def test_a_python_task_that_changes_its_rows_rebuilds_the_plan() -> None:
    exp = bar_experiment("hqp")
    model, x0 = exp.controller.model, exp.x0
    n = model.n_variables
    size = {"m": 1}
    user = CustomTask(
        "grow", lambda ctx: (ctx.x[: size["m"]].copy(), np.eye(size["m"], n)), gain=1.0
    )
    levels = [list(lv) for lv in exp.controller.levels] + [[user]]
    ctrl = Controller(model, levels, exp.controller.solver, engine="auto")
    ref = python_twin(ctrl)
    for m in (1, 1, 3, 3, 2, 2):  # a step whose rows change shape takes the Python path
        size["m"] = m
        a, b = ctrl.step(x0, 0.1, 0.01).result, ref.step(x0, 0.1, 0.01).result
        _assert_same_step(a, b)
    assert isinstance(a, FusedStepResult)


def test_a_fallback_chain_and_copies_keep_the_fused_step() -> None:
    exp = bar_experiment("hqp", ["resolution.fallback=[clik-damped]"])
    ref = python_twin(exp.controller)
    a = simulate(exp.controller, exp.x0, duration=0.3, dt=0.01)
    b = simulate(ref, exp.x0, duration=0.3, dt=0.01)
    assert exp.controller.fused_reason == ""
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-10)
    assert a.backend == b.backend and a.method == b.method
    for clone in (copy.deepcopy(exp.controller), pickle.loads(pickle.dumps(exp.controller))):
        res = clone.step(exp.x0, 0.1, 0.01).result
        assert isinstance(res, FusedStepResult)
        np.testing.assert_allclose(
            res.velocity, ref.step(exp.x0, 0.1, 0.01).result.velocity, atol=1e-12
        )


def test_engine_compiled_is_met_by_a_resolver_on_the_core() -> None:
    """A spatial grasp no compiled step covers (its contacts on user charts: the spatial grasp
    step covers planes, spheres and cylinders) with ``resolution.engine: compiled`` runs with
    the cascade on the core, as the configuration's engine documents; a Python resolver on the
    same stack is refused."""
    import dexik
    from dexik.kinematics.contact import Contact
    from dexik.kinematics.surface import UserChart

    root = Path(__file__).resolve().parents[2]
    exp = dexik.load(
        root / "configs" / "sphere_hqp.yaml",
        ["resolution.engine=compiled", "simulation.duration=0.03"],
    )
    charts = []
    for c in exp.model.contacts:
        s = c.surface
        chart = UserChart(s.point, dim=2, tangents=s.tangents, bounds=(s.lower, s.upper))
        charts.append(Contact(c.name, c.frame, chart, c.kind, xi=c.xi0, theta=c.theta0))
    model = GraspModel(exp.model.hand, charts, name=exp.model.name)
    c = exp.controller
    ctrl = Controller(model, c.levels, c.solver, level_names=c.level_names, engine="compiled")
    assert isinstance(ctrl.solver, CompiledHqpSolver) and "UserChart" in ctrl.fused_reason
    res = ctrl.step(exp.x0, 0.0, exp.dt).result
    assert not isinstance(res, FusedStepResult) and res.info["engine"] == "compiled"
    with pytest.raises(ModelError, match=r"engine 'compiled'"):
        Controller(ctrl.model, ctrl.levels, HqpSolver("default"), engine="compiled")
