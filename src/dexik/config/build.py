"""Build an :class:`~dexik.experiment.Experiment` from a configuration file.

:func:`load_experiment` loads and validates the file against :data:`dexik.config.spec.CONFIG`
(errors carry file:line:column and the key path), then builds the hand, object, contacts, tasks,
trajectory and solver. Errors of the model itself (an unknown fingertip, a contact that does not
close, a variable no task can find, an unknown backend) are raised as
:class:`~dexik.exceptions.ConfigError` located at the key that caused them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from dexik.config import spec
from dexik.config.schema import load_config, read_config
from dexik.config.yamlio import Node
from dexik.diagnostics import grasp_warnings
from dexik.exceptions import ConfigError, DexikError, SolverOptionError
from dexik.experiment import Experiment
from dexik.kinematics import surface as surf
from dexik.kinematics.chain import Frame, Hand, Joint, planar_chain, rpy_transform
from dexik.kinematics.contact import Contact
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.surface import Surface
from dexik.simulate import Controller, Signal
from dexik.solvers.factory import make_resolver, resolver_for_name
from dexik.solvers.fallback import CLIK_FALLBACKS, FallbackSolver
from dexik.solvers.hqp import HqpSolver
from dexik.solvers.nullspace import ClikSolver
from dexik.solvers.qp_backends import resolve_backend
from dexik.spatial import axis_angle_matrix, rot_z
from dexik.tasks.model_limits import LEVEL_NAME as MODEL_LIMITS_LEVEL
from dexik.tasks.model_limits import LimitMonitor, is_bound_task, model_limit_tasks
from dexik.tasks.registry import BuildContext, build_task
from dexik.tasks.task import FunctionTask, Task
from dexik.trajectory import Arc, InterpolatedOrientation, Line, Pause, Segment, Trajectory

T = TypeVar("T")
log = logging.getLogger(__name__)


def _located(node: Node, build: Callable[[], T], *, key: str | None = None) -> T:
    """Run ``build``; a model or solver error becomes a ConfigError at ``node``: at the key of the
    solver option it names (:class:`~dexik.exceptions.SolverOptionError`), else at ``key``."""
    try:
        return build()
    except ConfigError as exc:
        if exc.path is not None:  # located already
            raise
        raise node.error(exc.reason, key=exc.key or key) from exc
    except DexikError as exc:
        if isinstance(exc, SolverOptionError) and exc.option is not None:
            key = exc.option
        if key is not None and node.is_mapping and key in node:
            raise node.error(str(exc), key=key) from exc
        raise node.error(str(exc)) from exc


def _quoted_value_error(node: Node, message: str) -> ConfigError:
    """A ConfigError at the name (a string value or list item of ``node``) that ``message`` quotes
    first, e.g. ``variable: qA33`` for "unknown variable 'qA33'; ..." (else at ``node``)."""
    best: tuple[int, Node] | None = None
    for key, child in node.items():
        if key in ("type", "name"):
            continue
        for item in list(child) if child.is_sequence else [child]:
            if item.is_scalar and isinstance(item.scalar, str):
                at = message.find(repr(item.scalar))
                if at >= 0 and (best is None or at < best[0]):
                    best = (at, item)
    return (best[1] if best is not None else node).error(message)


def _rotation(spec: Any) -> np.ndarray:
    if isinstance(spec, (int, float)):
        return rot_z(float(spec))
    if "rpy" in spec:
        return rpy_transform((0.0, 0.0, 0.0), spec["rpy"])[:3, :3]
    return axis_angle_matrix(np.asarray(spec["axis"], dtype=float), float(spec["angle"]))


def _transform(origin: dict[str, Any]) -> np.ndarray:
    return rpy_transform(origin["xyz"], origin["rpy"])


# -- hand -----------------------------------------------------------------------------------------
def build_urdf_hand(data: dict[str, Any], node: Node) -> Hand:
    """``system.hand: {urdf: FILE | package://PKG/PATH, fingertips: [LINK | {name, link, offset}],
    root, mimic, package_path}`` (relative paths against the configuration file's directory).

    See :func:`dexik.kinematics.urdf.load_urdf`; a model error (missing file, unknown link,
    unsupported joint) is located at ``urdf`` (or at ``fingertips`` when it names a fingertip).
    """
    from dexik.kinematics.urdf import load_urdf

    tips: dict[str, dict[str, Any]] = {}
    for tip, tip_node in zip(data["fingertips"], node["fingertips"], strict=True):
        tip = {"link": tip, "offset": None} if isinstance(tip, str) else tip
        name = str(tip.get("name") or tip["link"])
        if name in tips:
            raise tip_node.error(f"fingertip name {name!r} is used twice; give a unique 'name'")
        tips[name] = {"link": tip["link"], "offset": tip["offset"]}
    source = Path(node.file)
    try:
        return load_urdf(
            data["urdf"],
            fingertips=tips,
            root=data["root"],
            mimic=data["mimic"],
            name=data["name"],
            package_path=data["package_path"] or (),
            base_dir=source.parent if source.is_file() else None,
            allow_pinned=data.get("mimic_pinned") == "allow",
        )
    except DexikError as exc:
        key = "fingertips" if "fingertip" in str(exc) else "urdf"
        if key == "urdf" and data["root"] is not None and "root link" in str(exc):
            key = "root"
        raise node.error(str(exc), key=key) from exc


def _chain(chain: dict[str, Any]) -> tuple[list[Joint], list[Frame]]:
    if chain["type"] == "planar":
        free = (-math.inf, math.inf)
        return planar_chain(
            chain["joints"],
            chain["lengths"],
            base=chain["base"],
            base_angle=chain["base_angle"],
            parent=chain["parent"],
            tip=chain["tip"],
            kinds=chain["types"],
            limits=[tuple(chain["limits"].get(name, free)) for name in chain["joints"]],
        )
    joints: list[Joint] = []
    parent = chain["parent"]
    for j in chain["joints"]:
        lo, hi = j["limits"] if j["limits"] is not None else (-math.inf, math.inf)
        axis = np.asarray(j["axis"])
        joints.append(Joint(j["name"], j["type"], parent, _transform(j["origin"]), axis, lo, hi))
        parent = j["name"]
    return joints, [Frame(chain["tip"]["name"], parent, _transform(chain["tip"]["offset"]))]


def build_hand(data: dict[str, Any], node: Node) -> Hand:
    if data.get("urdf") is not None:
        return build_urdf_hand(data, node)
    joints: list[Joint] = []
    frames: list[Frame] = []
    for chain, chain_node in zip(data["chains"], node["chains"], strict=True):
        js, fs = _located(chain_node, partial(_chain, chain))
        joints += js
        frames += fs
    return _located(node, lambda: Hand(joints, frames, name=data["name"]))


# -- object and contacts --------------------------------------------------------------------------
def build_surface(name: str, s: dict[str, Any]) -> Surface:
    kind = s["type"]
    if kind == "bar_face":
        return surf.bar_face(s["half_thickness"], s["side"], half_length=s["half_length"])
    if kind in ("line", "circle"):
        bounds = tuple(s["bounds"])
        if kind == "circle":
            return surf.PlanarCircle(s["radius"], s["center"], bounds=bounds, name=name)
        return surf.PlanarLine(
            s["point"], s["direction"], normal=s["normal"], bounds=bounds, name=name
        )
    patch = (s["bounds"]["lower"], s["bounds"]["upper"])
    if kind == "plane":
        return surf.Plane(s["origin"], s["u_axis"], s["v_axis"], bounds=patch, name=name)
    if kind == "sphere":
        return surf.Sphere(s["radius"], s["center"], bounds=patch, name=name)
    return surf.Cylinder(s["radius"], s["center"], s["axis"], bounds=patch, name=name)


def _contact(c: dict[str, Any], surface: Surface, kin: Any, R_o: np.ndarray) -> Contact:
    """A contact; ``theta: auto``: the angles that close it at the initial state."""
    theta = None if c["theta"] == "auto" else c["theta"]
    contact = Contact(c["name"], c["finger"], surface, c["type"], xi=c["xi"], theta=theta)
    if theta is not None:
        return contact
    frame = kin.frame_transforms[c["finger"]]
    return contact.with_initial(theta=contact.theta_for_pose(frame, R_o, contact.xi0))


def build_grasp(data: dict[str, Any], node: Node) -> tuple[GraspModel, np.ndarray]:
    """The grasp model and the initial state; ``theta: auto`` contacts are closed here."""
    hand = build_hand(data["hand"], node["hand"])
    obj, obj_node = data["object"], node["object"]
    surfaces = {
        name: _located(obj_node["surfaces"], partial(build_surface, name, s), key=name)
        for name, s in obj["surfaces"].items()
    }
    planar = len(obj["pose"]["position"]) == 2
    R_o = _rotation(obj["pose"]["orientation"])
    q_data, mode = data["initial"]["q"], data["initial"]["closure"]
    missing = [n for n in hand.joint_names if n not in q_data]
    if missing and mode == "check":
        raise node["initial"].error(
            f"no initial value for joints {missing}; with closure: check every joint of the hand "
            "needs one (closure: auto or solve starts them at the middle of their limits)",
            key="q",
        )
    extra = [n for n in q_data if n not in hand.joint_names]
    if extra:
        raise node["initial"]["q"].error(
            f"unknown joint {extra[0]!r}; joints of the hand: {hand.joint_names}", key=extra[0]
        )
    q0 = np.array([q_data.get(j.name, _mid_limits(j.lower, j.upper)) for j in hand.joints])
    kin = hand.forward(q0)
    contacts: list[Contact] = []
    for c, c_node in zip(data["contacts"], node["contacts"], strict=True):
        if c["surface"] not in surfaces:
            raise c_node.error(
                f"unknown surface {c['surface']!r}; surfaces of the object: {list(surfaces)}",
                key="surface",
            )
        if c["finger"] not in hand.frame_by_name:
            frames = list(hand.frame_by_name)
            raise c_node.error(
                f"unknown fingertip frame {c['finger']!r}; frames of the hand: {frames}",
                key="finger",
            )
        surface = surfaces[c["surface"]]
        if surface.planar != planar:
            kinds = ["spatial", "planar"]
            raise c_node.error(
                f"surface {c['surface']!r} is {kinds[surface.planar]} but the object pose is "
                f"{kinds[planar]}",
                key="surface",
            )
        contacts.append(_located(c_node, partial(_contact, c, surface, kin, R_o)))
    model = _located(node, lambda: GraspModel(hand, contacts, name=hand.name), key="contacts")
    x0 = model.initial_state(q0)
    # closure: the object pose through every finger must be the declared one
    p = np.asarray(obj["pose"]["position"], dtype=float)
    gaps, tol = _closure_gaps(model, x0, p, R_o), data["closure_tolerance"]
    if mode == "solve" or (mode == "auto" and gaps.max() > tol):
        return model, _solve_closure(model, x0, p, R_o, mode, node, float(gaps.max()))
    for c, (gap_p, gap_r), c_node in zip(model.contacts, gaps, node["contacts"], strict=True):
        if gap_p > tol or gap_r > tol:
            raise c_node.error(
                f"contact {c.name!r} does not close at the initial state: the object seen through "
                f"finger {c.frame!r} is {gap_p:.3g} m and {gap_r:.3g} rad away from "
                f"system.object.pose (allowed {tol:g}); fix q, xi or theta (theta: auto closes the "
                "orientation)"
            )
    return model, x0


def _mid_limits(lower: float, upper: float) -> float:
    """The start of a joint with no initial value: the middle of its limits (else 0, clipped)."""
    if math.isfinite(lower) and math.isfinite(upper):
        return 0.5 * (lower + upper)
    return min(max(0.0, lower), upper)


def _closure_gaps(model: GraspModel, x: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``(contacts, 2)``: how far (m, rad) the object seen through each finger is from the
    declared pose ``(p, R)``."""
    from dexik.kinematics.closure import pose_errors

    k = 2 if model.planar else 3
    E = pose_errors(model, x, p, R[:k, :k])[0].reshape(model.n_contacts, model.m)
    return np.stack([np.linalg.norm(E[:, :k], axis=1), np.linalg.norm(E[:, k:], axis=1)], 1)


def _solve_closure(
    model: GraspModel,
    x0: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    mode: str,
    node: Node,
    gap: float,
) -> np.ndarray:
    """``closure: solve`` (or ``auto`` on a state that does not close): the closed state from the
    initial values as a guess (:meth:`GraspModel.close`), said in the log; an unreachable contact
    is a ConfigError at that contact."""
    try:
        result = model.close(x0, p, R)
    except DexikError as exc:
        message = str(exc)
        for c, c_node in zip(model.contacts, node["contacts"], strict=True):
            if message.startswith(f"contact {c.name!r}"):
                raise c_node.error(f"{message} (system.initial.closure: {mode})") from exc
        raise node.error(message, key="contacts") from exc
    log.log(
        logging.WARNING if mode == "auto" else logging.INFO,
        "grasp %r: the initial state was %.3g away from closing; solved from it as a guess "
        "(system.initial.closure: %s): %s",
        model.name,
        gap,
        mode,
        result.describe(),
    )
    return result.x


# -- trajectory -----------------------------------------------------------------------------------
def _segment(
    seg: dict[str, Any], position: np.ndarray, orientation: Any, planar: bool
) -> tuple[Segment, np.ndarray, Any]:
    """One segment starting at ``position``/``orientation``; returns it and where it ends."""
    kind = seg["type"]
    if kind == "pause":
        return Pause(seg["duration"]), position, orientation
    o = None
    if seg["orientation"] is not None:
        o = InterpolatedOrientation(
            orientation, float(seg["orientation"]) if planar else _rotation(seg["orientation"])
        )
    end_orientation = orientation if o is None else o.end
    if kind == "line":
        end = np.asarray(seg["to"], dtype=float)
        if end.size != position.size:
            raise ConfigError(
                f"'to' has {end.size} coordinates, the trajectory {position.size}", key="to"
            )
        line = Line(tuple(position), tuple(end), seg["duration"], law=seg["law"], orientation=o)
        return line, end, end_orientation
    arc = Arc(
        tuple(seg["center"]),
        seg["radius"],
        seg["from"],
        seg["to"],
        seg["duration"],
        law=seg["law"],
        orientation=o,
        normal=seg["normal"],
    )
    return arc, np.asarray(arc.point(seg["to"]), dtype=float), end_orientation


def build_trajectory(data: dict[str, Any], node: Node, object_pose: dict[str, Any]) -> Trajectory:
    start = data["start"] if data["start"] is not None else object_pose
    position = np.asarray(start["position"], dtype=float)
    planar = position.size == 2
    orientation: Any = float(start["orientation"]) if planar else _rotation(start["orientation"])
    start_pose: Any = np.array([*position, orientation]) if planar else (position, orientation)
    segments: list[Segment] = []
    for seg, seg_node in zip(data["segments"], node["segments"], strict=True):
        segment, position, orientation = _located(
            seg_node, partial(_segment, seg, position, orientation, planar)
        )
        segments.append(segment)
    return _located(node, lambda: Trajectory(segments, start=start_pose), key="segments")


# -- solver ---------------------------------------------------------------------------------------
def _build_primary(
    r: dict[str, Any], model: GraspModel, node: Node
) -> tuple[ClikSolver | HqpSolver, str, str]:
    if r["method"] == "clik":
        names, w = model.variable_names, r["weights"]
        unknown = [k for k in w if k not in names]
        if unknown:
            raise node["weights"].error(
                f"unknown variable {unknown[0]!r}; variables: {names}", key=unknown[0]
            )
        weights = np.array([w.get(v, 1.0) for v in names]) if w else None
        options = (
            "inverse priority damping damping_mode epsilon lambda_max decentralized activation"
        )
        clik: ClikSolver = _located(  # type: ignore[assignment]
            node,
            lambda: make_resolver("clik", weights=weights, **{k: r[k] for k in options.split()}),
        )
        return clik, "clik", f"{r['inverse']}/{r['priority']}"
    solver: HqpSolver = _located(  # type: ignore[assignment]
        node,
        lambda: make_resolver(
            "hqp", **{k: r[k] for k in ("backend", "regularization", "damping", "options")}
        ),
        key="backend",
    )
    return solver, "hqp", r["backend"]


def _compiled_engine(r: dict[str, Any], solver: ClikSolver | HqpSolver, node: Node) -> Any:
    """``solver`` on the compiled core where ``resolution.engine`` asks for it and the core
    covers the options (:mod:`dexik.solvers.compiled`), else ``solver`` itself."""
    from dexik.solvers import compiled

    engine = r["engine"]
    if engine == "python" or (engine == "auto" and isinstance(solver, ClikSolver)):
        # auto keeps the CLIK on ClikSolver's fast path: with the model and the task rows in
        # Python, the compiled CLIK step measured 1.17x slower (benchmarks/bench_compiled.py);
        # a stack of built-in tasks takes the fused step anyway (Controller(engine=...))
        return solver
    covered = compiled.available()
    if isinstance(solver, HqpSolver):
        covered = covered and r["backend"] == "default" and solver.damping == 0.0
    else:
        covered = covered and (
            solver.inverse == "pinv"
            and solver.priority == "augmented"
            and not r["weights"]
            and not solver.decentralized
        )
    if not covered:
        if engine == "compiled":
            raise node.error(
                "engine 'compiled' covers hqp with backend 'default' and damping 0, and clik "
                "pinv/augmented without weights, centralized (and needs dexik._core built by "
                "`pip install -e .`); use engine 'auto' or 'python' for these options",
                key="engine",
            )
        return solver
    if isinstance(solver, HqpSolver):
        return compiled.CompiledHqpSolver(
            r["backend"], regularization=r["regularization"], options=r["options"]
        )
    return compiled.CompiledClikSolver(
        r["inverse"], r["priority"], rcond=solver.rcond, tol=solver.tol, activation=r["activation"]
    )


def build_solver(r: dict[str, Any], model: GraspModel, node: Node) -> tuple[Any, str, str]:
    """The configured resolution, wrapped in a :class:`FallbackSolver` when ``fallback`` is set."""
    solver, method, backend = _build_primary(r, model, node)
    solver = _compiled_engine(r, solver, node)
    if r["engine"] != "python":
        # the planar model evaluation on the compiled core too (equal to Python's to 1e-12)
        from dexik.kinematics.planar_compiled import use_compiled_model

        use_compiled_model(model)
    if not r["fallback"]:
        return solver, method, backend
    chain: list[tuple[str, Any]] = [(backend, solver)]
    for k, name in enumerate(r["fallback"]):
        if name not in CLIK_FALLBACKS:
            try:
                resolve_backend(name)
            except DexikError as exc:
                clik = ", ".join(CLIK_FALLBACKS)
                raise node["fallback"][k].error(f"{exc}; or a CLIK fallback: {clik}") from exc
        chain.append((name, resolver_for_name(name)))
    return FallbackSolver(chain), method, backend


# -- the whole file -------------------------------------------------------------------------------
def load_experiment(
    source: str | Path, *, overrides: Iterable[str] = (), figures: bool | None = None
) -> Experiment:
    """Load, validate and build a configuration file (``overrides``: ``KEY=VALUE`` strings)."""
    node = read_config(source, overrides)
    data = load_config(node, spec.CONFIG)
    return build_experiment(data, node, source=str(source), figures=figures)


def build_experiment(
    data: dict[str, Any], node: Node, *, source: str | None = None, figures: bool | None = None
) -> Experiment:
    model, x0 = build_grasp(data["system"], node["system"])
    trajectory = build_trajectory(
        data["trajectory"], node["trajectory"], data["system"]["object"]["pose"]
    )
    if trajectory.planar != model.planar:
        raise node["trajectory"].error(
            f"the trajectory is {'planar' if trajectory.planar else 'spatial'} but the grasp is "
            f"{'planar' if model.planar else 'spatial'}"
        )
    levels: list[list[Task]] = []
    names: list[str] = []
    gain_laws: dict[str, Any] = {}
    seen: dict[str, Node] = {}
    for lv, lv_node in zip(data["levels"], node["levels"], strict=True):
        tasks = []
        for t, t_node in zip(lv["tasks"], lv_node["tasks"], strict=True):
            context = BuildContext(trajectory=trajectory)
            task = _located(t_node, partial(build_task, t, context))
            if task.name in seen:
                raise t_node.error(
                    f"task name {task.name!r} is used twice (also at {seen[task.name].location()}); "
                    "give each task a unique 'name'"
                )
            seen[task.name] = t_node
            try:
                task.bind(model)
            except ConfigError:
                raise
            except DexikError as exc:
                raise _quoted_value_error(t_node, str(exc)) from exc
            if isinstance(task, FunctionTask) and task.mode == "track":
                gain_laws[task.name] = task.gain
            tasks.append(task)
        levels.append(tasks)
        names.append(lv["name"])
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise node.error(
            f"level name {dup[0]!r} is used twice; level names must be unique", key="levels"
        )
    limit_monitor = _model_limits(data["resolution"], model, levels, names)
    warnings = grasp_warnings(model, model.classify(x0), [t for lv in levels for t in lv])
    for text in warnings:
        log.warning("%s: %s", source or data["name"], text)
    solver, method, backend = build_solver(data["resolution"], model, node["resolution"])
    controller = _located(
        node,
        lambda: Controller(
            model, levels, solver, level_names=names, engine=data["resolution"]["engine"]
        ),
        key="levels",
    )
    signals = []
    reserved = {"time", "status", "pose_error", *model.variable_names}
    for name, coef in data["signals"].items():
        if name in reserved or name.startswith(("residual.", "gain.", "value.", "error.")):
            raise node["signals"].error(
                f"signal name {name!r} is taken by a column of the time series (a state variable, "
                "time, status, pose_error, residual.*, gain.*, value.*, error.*); choose another name",
                key=name,
            )
        unknown = [v for v in coef if v not in model.variable_names]
        if unknown:
            raise node["signals"][name].error(
                f"unknown variable {unknown[0]!r}; variables: {model.variable_names}",
                key=unknown[0],
            )
        signals.append(Signal(name, coef))
    sim = data["simulation"]
    if sim["duration"] < sim["dt"]:
        raise node["simulation"].error(
            f"duration {sim['duration']:g} s is shorter than one step (dt = {sim['dt']:g} s): "
            "nothing would be integrated; give a duration of at least dt",
            key="duration",
        )
    if sim["duration"] / sim["dt"] > 5e7:
        raise node["simulation"].error(
            f"duration / dt = {sim['duration'] / sim['dt']:.3g} steps; at most 5e7 are allowed",
            key="dt",
        )
    return Experiment(
        name=data["name"],
        model=model,
        x0=x0,
        controller=controller,
        trajectory=trajectory,
        duration=sim["duration"],
        dt=sim["dt"],
        integrator=sim["integrator"],
        signals=signals,
        method=method,
        backend=backend,
        resolved=data,
        source=source,
        figures=data["outputs"]["figures"] if figures is None else figures,
        gif=data["outputs"]["gif"],
        timing=data["outputs"]["timing"],
        gain_laws=gain_laws,
        limit_monitor=limit_monitor,
        warnings=warnings,
    )


def _model_limits(
    r: dict[str, Any], model: GraspModel, levels: list[list[Task]], names: list[str]
) -> LimitMonitor | None:
    """``resolution.model_limits``: HQP gets the model's limits as hard bounds (added to the first
    level when it holds bounds only, else in a new first level ``model_limits``); CLIK a monitor
    that warns when a variable no task covers leaves its limits."""
    if r["model_limits"] == "off":
        return None
    tasks = [t for level in levels for t in level]
    if r["method"] != "hqp":
        monitor = LimitMonitor(model, tasks)
        return monitor if monitor.limits else None
    extra = model_limit_tasks(
        model, tasks, gamma=r["model_limits_gamma"], velocity=r["model_limits"] == "with-velocity"
    )
    if extra:
        if all(is_bound_task(t) for t in levels[0]):
            levels[0].extend(extra)
        else:
            levels.insert(0, extra)
            names.insert(0, MODEL_LIMITS_LEVEL)
    return None
