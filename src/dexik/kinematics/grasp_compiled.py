"""A spatial grasp's model in one compiled call (``dexik._core.SpatialGrasp``).

:class:`CompiledSpatialGrasp` computes what :meth:`GraspModel.evaluate
<dexik.kinematics.grasp.GraspModel.evaluate>` computes for a spatial grasp (paper §II-B), in C++
(``src/cpp/spatial_grasp.cpp``): the hand's tree kinematics (eq. 1, ``src/cpp/spatial.cpp``),
then per contact i, with the chart quantities ``c(xi)``, ``dc/dxi``, the Gauss frame
``R_c^o(xi)`` and ``C(xi)`` (eq. 4) of the contact's surface in closed form,

    R_o,i = R_f R_c^f(theta) R_c^o(xi)^T,      o_o,i = p_f - r,   r = R_o,i c(xi)
    J~_i = [J_f, J_eta,i],   J_eta = [J_theta, -J_xi] (varying components)          (eq. 9)
    J_theta = [0; R_f T(theta)] (eq. 8),   J_xi = [R_o dc/dxi; R_o C] (eq. 5)
    G_i^T = [[I, -S(r)], [0, I]]

(``R_c^f(theta) = Rx(t1) Ry(t2) Rz(t3)``, ``T(theta) = [e_x, Rx(t1) e_y, Rx(t1) Ry(t2) e_z]``),
and the closure residuals ``[o_o,i - o_o,0; log(R_o,i R_o,0^T)]`` (:meth:`CompiledSpatialGrasp.
closure_residuals`: the object poses through the fingers coincide when all are zero).

Covered: every hand :func:`~dexik.kinematics.spatial_compiled.flat_tree` flattens (spatial trees,
URDF hands, mimic joints) and the surfaces :class:`~dexik.kinematics.surface.Plane`,
:class:`~dexik.kinematics.surface.Sphere` and :class:`~dexik.kinematics.surface.Cylinder` (exact
classes: a subclass may change the chart); :func:`unsupported_reason` says why another grasp is
not (a planar grasp, a :class:`~dexik.kinematics.surface.UserChart`). A state the Python model
rejects or warns about (a sphere's pole, ``|cos theta2| < 1e-3``) is refused with the reason
(:class:`~dexik.exceptions.ModelError` from :meth:`CompiledSpatialGrasp.evaluate`; the compiled
step hands such a step to the Python path, which raises or warns as usual).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dexik._types import FloatArray
from dexik.exceptions import ModelError
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.spatial_compiled import available, flat_tree
from dexik.kinematics.surface import Cylinder, Plane, Sphere

try:
    from dexik import _core  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - built by every install
    _core = None

__all__ = ["CompiledSpatialGrasp", "SpatialGraspArrays", "flat_grasp", "unsupported_reason"]

#: surface kinds of src/cpp/spatial_grasp.hpp
_PLANE, _SPHERE, _CYLINDER = 0, 1, 2


def _f(a: Any) -> FloatArray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1))


def unsupported_reason(model: GraspModel) -> str | None:
    """Why the core cannot evaluate ``model`` (None: it can)."""
    if _core is None or not available() or not hasattr(_core, "SpatialGrasp"):
        return "dexik._core is not built (`pip install -e .`)"
    if model.planar:
        return (
            f"grasp {model.name!r} is planar (the planar model: dexik.kinematics.planar_compiled)"
        )
    for c in model.contacts:
        if type(c.surface) not in (Plane, Sphere, Cylinder):
            return (
                f"grasp {model.name!r}: contact {c.name!r} lies on a "
                f"{type(c.surface).__name__} (the compiled model: Plane, Sphere, Cylinder)"
            )
    return None


def flat_grasp(model: GraspModel) -> dict[str, Any]:
    """The constants of a spatial ``model`` in the flat form of ``dexik._core.SpatialGrasp``;
    ModelError if :func:`unsupported_reason` gives a reason."""
    reason = unsupported_reason(model)
    if reason is not None:
        raise ModelError(f"compiled spatial grasp: {reason}")
    hand = model.hand
    full = getattr(hand, "full", hand)
    frame_index = {f.name: i for i, f in enumerate(full.frames)}
    contacts: list[dict[str, Any]] = []
    eye3 = np.eye(3)
    for c, sl in zip(model.contacts, model.contact_slices, strict=True):
        s = c.surface
        d: dict[str, Any] = {
            "frame": frame_index[c.frame],
            "radius": 1.0,
            "center": _f(np.zeros(3)),
            "a": _f([1.0, 0.0, 0.0]),
            "b": _f([0.0, 1.0, 0.0]),
            "frame_R": _f(eye3),
            "E": _f(eye3),
            "theta0": _f(c.theta0),
            "xi0": _f(c.xi0),
            "n_theta": c.n_theta,
            "n_xi": c.n_xi,
            "col": sl.start,
        }
        # the varying components are the first n_theta thetas and all or none of xi
        # (contact.py's masks); the core relies on it
        if not (
            c.theta_mask[: c.n_theta].all()
            and not c.theta_mask[c.n_theta :].any()
            and c.n_xi in (0, 2)
        ):  # pragma: no cover - fixed by Contact
            raise ModelError(f"contact {c.name!r}: contact variables the core does not order")
        if isinstance(s, Plane):
            d.update(surface=_PLANE, center=_f(s.origin), a=_f(s.a), b=_f(s.b))
            d["frame_R"] = _f(s._frame)
        elif isinstance(s, Sphere):
            d.update(surface=_SPHERE, center=_f(s.center), radius=float(s.radius))
        else:
            assert isinstance(s, Cylinder)
            d.update(surface=_CYLINDER, center=_f(s.center), radius=float(s.radius), E=_f(s.E))
        contacts.append(d)
    return {
        "tree": flat_tree(hand),
        "n": model.n_joints,
        "nv": model.n_variables,
        "contacts": contacts,
    }


@dataclass
class SpatialGraspArrays:
    """One compiled evaluation, stacked over the N contacts: ``J`` (N, 6, nv: the ``J~_i``),
    ``R_f``, ``R_o`` (N, 3, 3), ``p_f``, ``o_o``, ``r`` (N, 3), ``theta`` (N, 3), ``xi`` (N, 2),
    ``G_T`` (N, 6, 6)."""

    J: FloatArray
    R_f: FloatArray
    p_f: FloatArray
    theta: FloatArray
    xi: FloatArray
    R_o: FloatArray
    o_o: FloatArray
    r: FloatArray
    G_T: FloatArray


class CompiledSpatialGrasp:
    """The model of a spatial ``GraspModel`` in the compiled core (see the module docstring)."""

    def __init__(self, model: GraspModel) -> None:
        self.model = model
        self._core = _core.SpatialGrasp(flat_grasp(model))
        self._N = model.n_contacts
        self._nv = model.n_variables

    def evaluate(self, x: FloatArray) -> SpatialGraspArrays:
        """The grasp at ``x`` in one core call (fresh arrays); ModelError where the Python model
        raises or warns (a degenerate chart, a near-singular ``T(theta)``)."""
        x = np.ascontiguousarray(self.model.check_x(x), dtype=np.float64)
        out = np.empty(int(self._core.out_size))
        why = self._core.evaluate(x, out)
        if why:
            raise ModelError(f"grasp {self.model.name!r}: {why}")
        N, nv = self._N, self._nv
        sizes = [("J", 6 * nv, (6, nv)), ("R_f", 9, (3, 3)), ("p_f", 3, (3,))]
        sizes += [("theta", 3, (3,)), ("xi", 2, (2,)), ("R_o", 9, (3, 3)), ("o_o", 3, (3,))]
        sizes += [("r", 3, (3,)), ("G_T", 36, (6, 6))]
        fields: dict[str, FloatArray] = {}
        at = 0
        for name, size, shape in sizes:
            fields[name] = out[at : at + N * size].reshape(N, *shape)
            at += N * size
        return SpatialGraspArrays(**fields)

    def closure_residuals(self, x: FloatArray) -> FloatArray:
        """:meth:`GraspModel.closure_residuals
        <dexik.kinematics.grasp.GraspModel.closure_residuals>` in one core call: ``((N-1), 6)``, row ``i - 1`` the object pose through finger i minus
        the one through finger 0, ``[o_o,i - o_o,0; log(R_o,i R_o,0^T)]``."""
        x = np.ascontiguousarray(self.model.check_x(x), dtype=np.float64)
        out = np.empty(6 * max(self._N - 1, 0))
        why = self._core.closure(x, out)
        if why:
            raise ModelError(f"grasp {self.model.name!r}: {why}")
        return out.reshape(-1, 6)
