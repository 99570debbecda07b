"""The compiled spatial grasp model (dexik._core.SpatialGrasp) equals the Python GraspModel.

Contact frames, object poses through every finger, the extended Jacobians ``J~_i`` and the
``G_i^T`` against :meth:`GraspModel.evaluate` (the reference implementation ``fast=False`` and
the default fast path) to 1e-12: at random states of random trees with contacts of every type
on planes, spheres and cylinders (mixed in one grasp), and at random states of
``configs/sphere_hqp.yaml`` and ``configs/allegro_hqp.yaml`` (the URDF hand: ``peers``). The
Jacobians against central finite differences of the compiled object poses (eq. 9:
``G_i^-T J~_i xdot`` is the object twist through finger i). States the Python model rejects or
warns about are refused with a reason.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import dexik
from dexik.exceptions import ModelError, SingularityWarning, SurfaceError
from dexik.kinematics.contact import Contact
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.grasp_compiled import CompiledSpatialGrasp, unsupported_reason
from dexik.kinematics.surface import Cylinder, Plane, Sphere, UserChart
from kin_helpers import (
    FD_TOL,
    fd_twist,
    has_robot_data,
    random_spatial_hand,
    random_xi,
    spatial_surfaces,
)

TOL = 1e-12
ROOT = Path(__file__).resolve().parents[2]


def _mixed_grasp(rng: np.random.Generator, kinds: list[str]) -> tuple[GraspModel, np.ndarray]:
    """A random tree whose contacts (of the given kinds) lie on random planes, spheres and
    cylinders, one surface per contact."""
    hand = random_spatial_hand(rng, shared=bool(rng.random() < 0.5), fingers=len(kinds))
    surfaces = [s for s in spatial_surfaces() if type(s) in (Plane, Sphere, Cylinder)]
    contacts = []
    for f, kind in enumerate(kinds):
        s = surfaces[int(rng.integers(0, len(surfaces)))]
        theta = rng.uniform(-1.0, 1.0, 3)
        contacts.append(Contact(f"c{f}", f"tip{f}", s, kind, xi=random_xi(s, rng), theta=theta))
    model = GraspModel(hand, contacts)
    return model, model.initial_state(rng.uniform(-1.5, 1.5, hand.n_joints))


def _check_equal(model: GraspModel, compiled: CompiledSpatialGrasp, x: np.ndarray) -> None:
    a = compiled.evaluate(x)
    np.testing.assert_allclose(
        compiled.closure_residuals(x), model.closure_residuals(x), rtol=0, atol=TOL
    )
    for fast in (False, True):
        ref = model.evaluate(x, fast=fast)
        np.testing.assert_allclose(a.J, np.array(ref.J_extended), rtol=0, atol=TOL)
        for i, cs in enumerate(ref.contacts):
            for name in ("R_f", "p_f", "theta", "xi", "R_o", "o_o", "r", "G_T"):
                np.testing.assert_allclose(
                    getattr(a, name)[i], getattr(cs, name), rtol=0, atol=TOL, err_msg=name
                )


@pytest.mark.parametrize("seed", range(12))
def test_random_grasps_equal_the_python_model(seed: int) -> None:
    rng = np.random.default_rng(seed)
    kinds = [str(k) for k in rng.choice(["point", "hard", "soft"], size=int(rng.integers(1, 5)))]
    model, x = _mixed_grasp(rng, kinds)
    compiled = CompiledSpatialGrasp(model)
    for _ in range(5):
        _check_equal(model, compiled, x)
        x = x + rng.normal(scale=0.3, size=x.size)
        x[model.n_joints :] = np.clip(x[model.n_joints :], -1.2, 1.2)  # thetas, xi off the poles


def _object_pose(compiled: CompiledSpatialGrasp, i: int):
    def pose(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = compiled.evaluate(x)
        return a.o_o[i], a.R_o[i]

    return pose


@pytest.mark.parametrize("seed", range(6))
def test_extended_jacobians_against_finite_differences(seed: int) -> None:
    """``v_o,i = G_i^-T J~_i xdot`` (eq. 9): the twist of the object pose through finger i."""
    rng = np.random.default_rng(100 + seed)
    model, x = _mixed_grasp(rng, ["point", "hard", "soft"])
    compiled = CompiledSpatialGrasp(model)
    a = compiled.evaluate(x)
    for i in range(model.n_contacts):
        G_inv_T = a.G_T[i].copy()
        G_inv_T[:3, 3:] = -G_inv_T[:3, 3:]
        J_o = G_inv_T @ a.J[i]
        fd = fd_twist(_object_pose(compiled, i), x)
        scale = 1.0 + np.abs(fd).max()
        np.testing.assert_allclose(J_o, fd, rtol=0, atol=FD_TOL * scale)
        # the columns of the other contacts' variables are zero
        others = np.ones(model.n_variables, dtype=bool)
        others[: model.n_joints] = False
        others[model.contact_slices[i]] = False
        assert not np.any(a.J[i][:, others])


def _config_states(name: str, count: int, rng: np.random.Generator):
    exp = dexik.load(ROOT / "configs" / name)
    model = exp.model
    lo = np.where(np.isfinite(model.hand.lower_limits), model.hand.lower_limits, -1.0)
    hi = np.where(np.isfinite(model.hand.upper_limits), model.hand.upper_limits, 1.0)
    states = []
    for _ in range(count):
        x = exp.x0.copy()
        x[: model.n_joints] = rng.uniform(lo, hi)
        x[model.n_joints :] += rng.normal(scale=0.4, size=model.n_contact_variables)
        states.append(x)
    return model, [exp.x0, *states]


@pytest.mark.parametrize(
    "config",
    [
        "sphere_hqp.yaml",
        pytest.param(
            "allegro_hqp.yaml",
            marks=[
                pytest.mark.peers,
                pytest.mark.skipif(not has_robot_data(), reason="needs example-robot-data"),
            ],
        ),
    ],
)
def test_config_grasps_equal_the_python_model(config: str) -> None:
    model, states = _config_states(config, 20, np.random.default_rng(7))
    assert unsupported_reason(model) is None
    compiled = CompiledSpatialGrasp(model)
    assert float(np.abs(compiled.closure_residuals(states[0])).max()) <= 1e-9  # loaded: closed
    for x in states:
        _check_equal(model, compiled, x)
    fd = fd_twist(_object_pose(compiled, 0), states[1])
    a = compiled.evaluate(states[1])
    G_inv_T = a.G_T[0].copy()
    G_inv_T[:3, 3:] = -G_inv_T[:3, 3:]
    np.testing.assert_allclose(G_inv_T @ a.J[0], fd, rtol=0, atol=FD_TOL * (1 + np.abs(fd).max()))


def test_refused_states_and_grasps() -> None:
    """A sphere's pole (the Python model raises) and a near-singular T(theta) (it warns) are
    refused with the reason; a user chart and a planar grasp are not covered."""
    rng = np.random.default_rng(3)
    hand = random_spatial_hand(rng, fingers=2)
    ball = Sphere(0.2)
    contacts = [
        Contact("a", "tip0", ball, "point", xi=[0.3, 0.2], theta=[0.1, 0.2, 0.3]),
        Contact("b", "tip1", ball, "hard", xi=[1.0, -0.3], theta=[0.0, 0.1, 0.0]),
    ]
    model = GraspModel(hand, contacts)
    compiled = CompiledSpatialGrasp(model)
    x = model.initial_state(np.zeros(hand.n_joints))
    pole = x.copy()
    pole[model.contact_slices[0].stop - 1] = math.pi / 2  # v of the point contact
    with pytest.raises(SurfaceError):
        model.evaluate(pole)
    with pytest.raises(ModelError, match="degenerate chart"):
        compiled.evaluate(pole)
    singular = x.copy()
    singular[model.contact_slices[1].start + 1] = math.pi / 2 - 1e-4  # theta2 of contact b
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SingularityWarning):
            model.evaluate(singular)
    with pytest.raises(ModelError, match="near-singular"):
        compiled.evaluate(singular)
    chart = UserChart(lambda u: np.array([u[0], u[1], 0.0]), dim=2)
    user = GraspModel(hand, [Contact("a", "tip0", chart, "hard", xi=[0.0, 0.0])])
    reason = unsupported_reason(user)
    assert reason is not None and "UserChart" in reason
    with pytest.raises(ModelError, match="UserChart"):
        CompiledSpatialGrasp(user)


MIMIC_URDF = """<robot name="mimic_grasp">
  <link name="palm"/><link name="a"/><link name="b"/><link name="c"/>
  <link name="tip_b"/><link name="tip_c"/>
  <joint name="j0" type="revolute"><parent link="palm"/><child link="a"/>
    <origin xyz="0 0.02 0.05" rpy="0.1 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.04" rpy="0 0.2 0"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1.2" velocity="2" effort="1"/>
    <mimic joint="j0" multiplier="0.7" offset="0.05"/></joint>
  <joint name="fix" type="fixed"><parent link="b"/><child link="tip_b"/>
    <origin xyz="0 0 0.03" rpy="0 0 0.5"/></joint>
  <joint name="s" type="prismatic"><parent link="palm"/><child link="c"/>
    <origin xyz="0.03 0 0.01"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.05" velocity="1" effort="1"/></joint>
  <joint name="fix2" type="fixed"><parent link="c"/><child link="tip_c"/>
    <origin xyz="0.01 0 0.02" rpy="0.3 0 0"/></joint>
</robot>
"""


def test_a_urdf_hand_with_mimic_joints(tmp_path: Path) -> None:
    """The joint map q_full = M q + c of a mimic hand: J~_i over the independent joints."""
    from dexik.kinematics.urdf import load_urdf

    path = tmp_path / "mimic.urdf"
    path.write_text(MIMIC_URDF)
    hand = load_urdf(path, fingertips=["tip_b", "tip_c"], mimic="linear")
    assert getattr(hand, "full", None) is not None
    contacts = [
        Contact("b", "tip_b", Sphere(0.05), "point", xi=[0.4, 0.3], theta=[0.2, -0.3, 0.1]),
        Contact("c", "tip_c", Plane(), "soft", xi=[0.01, 0.02], theta=[0.1, 0.2, 0.3]),
    ]
    model = GraspModel(hand, contacts)
    compiled = CompiledSpatialGrasp(model)
    rng = np.random.default_rng(11)
    for _ in range(5):
        x = model.initial_state(rng.uniform(-0.5, 0.5, hand.n_joints))
        x[model.n_joints :] += rng.normal(scale=0.3, size=model.n_contact_variables)
        _check_equal(model, compiled, x)
    a = compiled.evaluate(x)
    for i in range(2):
        G_inv_T = a.G_T[i].copy()
        G_inv_T[:3, 3:] = -G_inv_T[:3, 3:]
        fd = fd_twist(_object_pose(compiled, i), x)
        np.testing.assert_allclose(G_inv_T @ a.J[i], fd, rtol=0, atol=FD_TOL * (1 + abs(fd).max()))
