"""The compiled spatial grasp step (dexik.solvers.grasp_compiled, src/cpp/grasp_step.cpp)
against the Python path.

The reference is :meth:`Controller.step` with ``engine="python"`` on the same model, tasks and
solver object: the Python spatial model and task rows, then the solver (for HQP the certified
cascade of the core, which :class:`CompiledHqpSolver` calls with the Python rows; for CLIK
``ClikSolver``). Closed-loop runs of ``configs/sphere_hqp.yaml`` and ``configs/allegro_hqp.yaml``
(``peers``: the URDF) must give the same states (1e-9), statuses, reports and recorded columns;
random stacks of the covered task types on random spatial grasps (every contact type on planes,
spheres and cylinders) the same velocities and reports (1e-10); a stack the step does not cover
keeps the Python path with the reason, a state the compiled model refuses takes the Python path
for that step.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import dexik
from dexik.exceptions import SingularityWarning, SurfaceError
from dexik.kinematics.contact import Contact
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.surface import Cylinder, Plane, Sphere
from dexik.simulate import Controller, simulate
from dexik.solvers import compiled
from dexik.solvers.compiled import CompiledHqpSolver
from dexik.solvers.fused import FusedStepResult
from dexik.solvers.grasp_compiled import ENGINE, CompiledGraspStepResult
from dexik.solvers.hqp import HqpSolver
from dexik.solvers.nullspace import ClikSolver
from dexik.spatial import axis_angle_matrix
from dexik.tasks.activation import Constant, Ramp, Saturating, SmoothStep, Threshold
from dexik.tasks.contact_patch import ContactPatchTask
from dexik.tasks.custom import CustomTask
from dexik.tasks.joint_limit import JointLimitTask
from dexik.tasks.object_pose import ObjectPoseTask
from dexik.tasks.posture import PostureTask
from dexik.tasks.rate_bounds import RateBoundsTask
from dexik.tasks.regularization import RegularizationTask
from dexik.trajectory import InterpolatedOrientation, Line, Pause, Trajectory
from kin_helpers import has_robot_data, random_spatial_hand, random_xi, spatial_surfaces
from step_compare import assert_same_step, python_twin

pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")
ROOT = Path(__file__).resolve().parents[2]


ALLEGRO = pytest.param(
    "allegro_hqp.yaml",
    marks=[
        pytest.mark.peers,
        pytest.mark.skipif(not has_robot_data(), reason="needs example-robot-data"),
    ],
)


def _assert_same_step(a, b, tol: float = 1e-10) -> None:
    assert_same_step(a, b, tol, scaled_residuals=True)


# --------------------------------------------------------------------------------------------
# the two spatial configurations, closed loop


@pytest.mark.parametrize("config", ["sphere_hqp.yaml", ALLEGRO])
def test_config_runs_equal_the_python_path(config: str) -> None:
    runs = {}
    for engine in ("auto", "python"):
        exp = dexik.load(ROOT / "configs" / config, ["simulation.duration=1.5"])
        exp.controller.engine = engine
        h = simulate(exp.controller, exp.x0, duration=exp.duration, dt=exp.dt, signals=exp.signals)
        assert h.failure is None
        runs[engine] = (exp, h)
    (exp_c, fast), (_, python) = runs["auto"], runs["python"]
    ctrl = exp_c.controller
    assert ctrl.fused_reason == ""
    np.testing.assert_allclose(fast.states, python.states, rtol=0, atol=1e-9)
    assert fast.statuses == python.statuses
    assert fast.extra == python.extra
    for field in ("signals", "residuals", "gains", "tasks"):
        a, b = getattr(fast, field), getattr(python, field)
        assert list(a) == list(b), field  # the same columns, in the same order
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-11, err_msg=key)
    ref = python_twin(ctrl)
    for k in range(0, python.steps - 1, 9):
        x, t = python.states[k], float(python.time[k])
        out_c = ctrl.step(x, t, exp_c.dt, commit=False)
        out_p = ref.step(x, t, exp_c.dt, commit=False)
        a, b = out_c.result, out_p.result
        assert isinstance(a, CompiledGraspStepResult) and a.info["engine"] == ENGINE
        _assert_same_step(a, b)
        assert a.info["ranks"] == b.info["ranks"]
    # the rows rebuilt from the buffer equal the Python tasks' rows
    for lc, lp in zip(out_c.levels, out_p.levels, strict=True):
        for tc, tp in zip(lc.tasks, lp.tasks, strict=True):
            assert (tc.name, tc.kind, tc.active) == (tp.name, tp.kind, tp.active)
            np.testing.assert_allclose(tc.J, tp.J, rtol=0, atol=1e-12)
            if tc.kind == "equality":
                np.testing.assert_allclose(tc.target, tp.target, rtol=0, atol=1e-11)
                if tp.error is not None:
                    np.testing.assert_allclose(tc.error, tp.error, rtol=0, atol=1e-12)
            else:
                np.testing.assert_allclose(tc.lower_or_inf(), tp.lower_or_inf(), atol=1e-12)
                np.testing.assert_allclose(tc.upper_or_inf(), tp.upper_or_inf(), atol=1e-12)
            assert tc.info.keys() == tp.info.keys()


def test_config_against_the_python_cascade() -> None:
    """Independent of the core's cascade: HqpSolver (DAQP, the Python cascade) on the states of
    a compiled sphere_hqp run."""
    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml", ["simulation.duration=1.0"])
    h = simulate(exp.controller, exp.x0, duration=exp.duration, dt=exp.dt)
    assert h.failure is None
    c = exp.controller
    ref = Controller(c.model, c.levels, HqpSolver(), level_names=c.level_names)
    for k in range(0, h.steps - 1, 10):
        x, t = h.states[k], float(h.time[k])
        a = c.step(x, t, exp.dt, commit=False).result
        b = ref.step(x, t, exp.dt, commit=False).result
        assert a.info["engine"] == ENGINE
        assert a.status == b.status
        np.testing.assert_allclose(a.velocity, b.velocity, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------------------------
# random stacks on random spatial grasps


def _rotation(rng: np.random.Generator, scale: float) -> np.ndarray:
    return axis_angle_matrix(rng.normal(size=3), float(rng.uniform(-scale, scale)))


def _trajectory(rng: np.random.Generator) -> Trajectory:
    p0 = rng.uniform(-0.5, 0.5, 3)
    R0 = _rotation(rng, 2.0)
    p1 = p0 + rng.uniform(-0.2, 0.2, 3)
    R1 = _rotation(rng, 0.5) @ R0
    return Trajectory(
        [Pause(0.1), Line(tuple(p0), tuple(p1), 1.0, orientation=InterpolatedOrientation(R0, R1))],
        start=(p0, R0),
    )


def _law(rng: np.random.Generator, start: float):
    kind = int(rng.integers(0, 4))
    scale = float(rng.uniform(0.5, 20.0))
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
        return {"mode": "bound", "lower": min(lo, hi), "upper": max(lo, hi), "gamma": 0.5}
    ref = value + rng.normal(scale=0.3, size=dim if rng.random() < 0.5 else 1)
    kw = {
        "reference": ref if ref.size > 1 else float(ref[0]),
        "gain": _law(rng, value + float(rng.normal(scale=0.2))),
        "gain_input": str(rng.choice(["value", "abs", "error_norm"])),
        "weight": float(rng.choice([1.0, rng.uniform(0.1, 4.0)])),
    }
    if rng.random() < 0.25:
        on = value + float(rng.normal(scale=0.2))
        kw["threshold"] = Threshold(on, on - 0.05, "above")
    return kw


def _random_stack(rng: np.random.Generator, model: GraspModel, x: np.ndarray, hqp: bool):
    names = model.variable_names
    n_tasks = 0

    def name() -> str:
        nonlocal n_tasks
        n_tasks += 1
        return f"t{n_tasks}"

    gain = rng.uniform(0, 50, 6) if rng.random() < 0.3 else float(rng.uniform(0, 50))
    pool: list = [ObjectPoseTask(_trajectory(rng), gain=gain, name=name())]
    for _ in range(int(rng.integers(0, 5))):
        r = rng.random()
        j = int(rng.integers(0, len(names)))
        if r < 0.25:
            kw = _function_kwargs(rng, float(x[j]), hqp, 1)
            pool.append(JointLimitTask(names[j], name=name(), **kw))
        elif r < 0.5:
            chosen = list(dict.fromkeys(str(rng.choice(names)) for _ in range(3)))
            value = float(np.mean([x[names.index(v)] for v in chosen]))
            kw = _function_kwargs(rng, value, hqp, len(chosen))
            pool.append(PostureTask(chosen, name=name(), **kw))
        elif r < 0.65:
            pool.append(RegularizationTask(name=name(), weight=float(rng.uniform(0.1, 2.0))))
        elif r < 0.8 and hqp:
            pool.append(RateBoundsTask(limit=float(rng.uniform(0.5, 3.0)), name=name()))
        elif hqp:
            pool.append(ContactPatchTask(name=name(), gamma=float(rng.uniform(0.1, 1.0))))
    if rng.random() < 0.5:  # the pose first, as in the configurations, or anywhere
        rng.shuffle(pool)  # type: ignore[arg-type]
    levels: list[list] = []
    for task in pool:
        if levels and rng.random() < 0.35:
            levels[-1].append(task)
        else:
            levels.append([task])
    return levels


def _random_grasp(rng: np.random.Generator) -> tuple[GraspModel, np.ndarray]:
    surfaces = [s for s in spatial_surfaces() if type(s) in (Plane, Sphere, Cylinder)]
    kinds = [str(k) for k in rng.choice(["point", "hard", "soft"], size=int(rng.integers(1, 4)))]
    hand = random_spatial_hand(rng, shared=bool(rng.random() < 0.5), fingers=len(kinds))
    contacts = []
    for f, kind in enumerate(kinds):
        s = surfaces[int(rng.integers(0, len(surfaces)))]
        theta = rng.uniform(-1.0, 1.0, 3)
        contacts.append(Contact(f"c{f}", f"tip{f}", s, kind, xi=random_xi(s, rng), theta=theta))
    model = GraspModel(hand, contacts)
    return model, model.initial_state(rng.uniform(-1.5, 1.5, hand.n_joints))


@pytest.mark.filterwarnings("ignore::dexik.exceptions.SingularityWarning")  # declined steps
@pytest.mark.parametrize("method", ["hqp", "clik"])
def test_random_stacks_equal_the_python_path(method: str) -> None:
    _random_trials(method, {"hqp": 41, "clik": 42}[method], 60)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::dexik.exceptions.SingularityWarning")
@pytest.mark.parametrize("method", ["hqp", "clik"])
def test_many_random_stacks_equal_the_python_path(method: str) -> None:
    _random_trials(method, {"hqp": 141, "clik": 142}[method], 1000)


def _random_trials(method: str, seed: int, trials: int) -> None:
    rng = np.random.default_rng(seed)
    hqp = method == "hqp"
    compiled_steps = 0
    for _ in range(trials):
        model, x = _random_grasp(rng)
        levels = _random_stack(rng, model, x, hqp)
        solver = CompiledHqpSolver() if hqp else ClikSolver("pinv", "augmented")
        ctrl = Controller(model, levels, solver, engine="auto")
        ref = python_twin(ctrl)
        t, dt = float(rng.uniform(0, 1.2)), 0.01
        stateful = [
            task._threshold_state for task in ctrl.tasks if getattr(task, "_threshold_state", None)
        ]
        for commit in (False, True, True):
            before = [st.active for st in stateful]
            b = ref.step(x, t, dt, commit=commit).result
            after = [st.active for st in stateful]
            for st, v in zip(stateful, before, strict=True):
                st.active = v
            a = ctrl.step(x, t, dt, commit=commit).result
            assert [st.active for st in stateful] == after
            assert ctrl.fused_reason == "" or ctrl.fused_reason.startswith("step declined")
            if isinstance(a, FusedStepResult):
                assert a.info["engine"] == ENGINE
                compiled_steps += 1
                _assert_same_step(a, b)
            else:
                _assert_same_step(a, b, tol=0.0)
            x = x + dt * b.velocity
            t += dt
    assert compiled_steps >= 0.9 * trials * 3, compiled_steps


# --------------------------------------------------------------------------------------------
# mixed stacks, targets, what is not covered


def test_a_mixed_stack_and_new_targets_and_gains() -> None:
    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml")
    c = exp.controller
    model, x0 = c.model, exp.x0
    n = model.n_variables
    e0 = np.eye(1, n, 0)
    user = CustomTask(
        "user_track",
        lambda ctx: (np.array([math.sin(ctx.x[0])]), math.cos(ctx.x[0]) * e0),
        reference=0.1,
        gain=2.0,
    )
    levels = [list(lv) for lv in c.levels] + [[user]]
    names = [*c.level_names, "user"]
    ctrl = Controller(model, levels, c.solver, level_names=names, engine="auto")
    ref = python_twin(ctrl)
    h_c = simulate(ctrl, x0, duration=0.3, dt=exp.dt, integrator="rk4")
    h_p = simulate(ref, x0, duration=0.3, dt=exp.dt, integrator="rk4")
    assert ctrl.fused_reason == "" and ctrl._fused is not None and ctrl._fused._external
    np.testing.assert_allclose(h_c.states, h_p.states, rtol=0, atol=1e-10)
    for field in ("residuals", "gains", "tasks"):
        a, b = getattr(h_c, field), getattr(h_p, field)
        assert list(a) == list(b), field
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-11, err_msg=key)
    pose = next(t for t in ctrl.tasks if isinstance(t, ObjectPoseTask))
    x = h_c.states[-1]
    pose.set_target(_trajectory(np.random.default_rng(4)))  # read at the next step
    a, b = ctrl.step(x, 0.5, exp.dt).result, ref.step(x, 0.5, exp.dt).result
    assert a.info["engine"] == ENGINE
    _assert_same_step(a, b)
    pose.K = np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0])  # a new gain: the step is rebuilt
    a, b = ctrl.step(x, 0.5, exp.dt).result, ref.step(x, 0.5, exp.dt).result
    assert a.info["engine"] == ENGINE
    _assert_same_step(a, b)


def test_what_the_step_does_not_cover_keeps_the_python_path() -> None:
    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml")
    c = exp.controller
    model, x0 = c.model, exp.x0
    osqp = Controller(model, c.levels, HqpSolver("osqp"), level_names=c.level_names, engine="auto")
    res = osqp.step(x0, 0.0, exp.dt).result
    assert res.info["engine"] == "python" and "osqp" in str(res.info["fused_failure"])
    pose = next(t for t in c.tasks if isinstance(t, ObjectPoseTask))
    twice = [list(lv) for lv in c.levels] + [[ObjectPoseTask(pose.trajectory, name="again")]]
    ctrl = Controller(model, twice, c.solver, engine="auto")
    res = ctrl.step(x0, 0.0, exp.dt).result
    assert res.info["engine"] != ENGINE and "more than one object pose" in ctrl.fused_reason


def test_a_state_the_compiled_model_refuses_takes_the_python_path() -> None:
    """Near the XYZ-Euler singularity the Python model warns: the compiled step declines and
    the Python path takes the step (and warns)."""
    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml")
    c = exp.controller
    x = exp.x0.copy()
    x[c.model.index("theta2_1")] = math.pi / 2 - 1e-4
    ref = python_twin(c)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        a = c.step(x, 0.0, exp.dt).result
    assert any(issubclass(w.category, SingularityWarning) for w in seen)
    assert a.info["engine"] != ENGINE and c.fused_reason.startswith("step declined")
    assert "near-singular" in c.fused_reason
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = ref.step(x, 0.0, exp.dt).result
    _assert_same_step(a, b, tol=0.0)
    a = c.step(exp.x0, 0.0, exp.dt).result  # the next regular state: compiled again
    assert a.info["engine"] == ENGINE


def test_clik_closed_loop_and_engine_compiled() -> None:
    """CLIK pinv/augmented (eq. 13) on the sphere's equality levels, closed loop, equals the
    Python path; ``resolution.engine: compiled`` takes the compiled spatial step."""
    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml", ["resolution.engine=compiled"])
    c = exp.controller
    res = c.step(exp.x0, 0.0, exp.dt).result
    assert c.fused_reason == "" and res.info["engine"] == ENGINE
    levels = [list(lv) for lv in c.levels[1:]]  # object pose > posture
    runs = []
    for engine in ("auto", "python"):
        for level in levels:
            for task in level:
                task.reset()
        ctrl = Controller(
            c.model,
            levels,
            ClikSolver("pinv", "augmented"),
            level_names=c.level_names[1:],
            engine=engine,
        )
        h = simulate(ctrl, exp.x0, duration=0.8, dt=exp.dt)
        assert h.failure is None
        runs.append((ctrl, h))
    (ctrl, fast), (_, python) = runs
    assert ctrl.fused_reason == ""
    assert ctrl.step(fast.states[-1], 0.8, exp.dt).result.info["engine"] == ENGINE
    np.testing.assert_allclose(fast.states, python.states, rtol=0, atol=1e-9)
    assert fast.statuses == python.statuses
    for field in ("residuals", "gains", "tasks"):
        a, b = getattr(fast, field), getattr(python, field)
        assert list(a) == list(b), field
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-11, err_msg=key)


def test_a_pole_without_an_object_pose_task_is_the_python_paths_error() -> None:
    """The model is evaluated at every step, as on the Python path: at a sphere's pole the
    compiled step declines and the Python path raises, with no task reading the model."""
    rng = np.random.default_rng(8)
    hand = random_spatial_hand(rng, fingers=1)
    model = GraspModel(hand, [Contact("a", "tip0", Sphere(0.2), "point", xi=[0.3, 0.2])])
    x = model.initial_state(np.zeros(hand.n_joints))
    ctrl = Controller(model, [[RegularizationTask()]], CompiledHqpSolver(), engine="auto")
    assert ctrl.step(x, 0.0, 0.01).result.info["engine"] == ENGINE
    x[model.index("v_a")] = math.pi / 2
    with pytest.raises(SurfaceError, match="degenerate"):
        ctrl.step(x, 0.0, 0.01)
    assert "degenerate chart" in ctrl.fused_reason


def test_copies_and_pickles_compile_the_step_again() -> None:
    import copy
    import pickle

    exp = dexik.load(ROOT / "configs" / "sphere_hqp.yaml")
    c = exp.controller
    a = c.step(exp.x0, 0.1, exp.dt).result
    for clone in (copy.deepcopy(c), pickle.loads(pickle.dumps(c))):
        b = clone.step(exp.x0, 0.1, exp.dt).result
        assert b.info["engine"] == ENGINE
        np.testing.assert_allclose(b.velocity, a.velocity, rtol=0, atol=1e-12)
