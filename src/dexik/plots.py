r"""Figures of a run and of a comparison of runs (the paper's §IV case study), and an animation.

:func:`plot_run` writes the figures of one :class:`~dexik.simulate.TimeHistory`:

==========================  ==========================================================================
``fig3_snapshots.png``      the hand and the object at a few instants (planar: links as polylines
                            from the joint positions, fingertips, the object outline placed at the
                            pose computed through finger 1; spatial: a 3-D view of the links, the
                            fingertips and the object frame)
``fig4_path.png``           the object path: desired (trajectory) and actual (through finger 1)
``fig5_gains.png``          the gain laws :math:`k(v)` of the secondary tasks against their variable,
                            and the gains recorded over time (``history.gains``)
``fig6_pose_error.png``     :math:`\frac1N\sum_i \lVert e_i \rVert` (``residuals["pose_error"]``)
``<file>`` declared         one signal with its reference lines, per ``outputs.signal_figures`` item
                            of the configuration (:class:`FigureSelection`; the case study's
                            ``fig7_q3.png``, ``fig8_d13.png``)
``fig9_contacts.png``       the contact abscissae :math:`\xi` of every contact over time (varying ones
                            from the state, constant ones as flat lines)
``fig_signals.png``         every recorded signal, one panel each
``fig_residuals.png``       the residual of every priority level (log scale)
``motion.gif``              the snapshots animated (subsampled, small dpi)
==========================  ==========================================================================

A figure whose data is missing (no trajectory, a declared signal not recorded, ...) is skipped with a log
message, never an error. :func:`plot_comparison` overlays several runs as the paper does: the run
without secondary tasks dashed, the run with them solid, a third one (e.g. HQP) solid in another
colour (:func:`default_styles`).

The object pose through finger i is that of eq. (9) of the paper (``GraspModel``:
:math:`\phi_{o,i} = \phi_{f,i} + \theta_i - \alpha_i`, :math:`o_{o,i} = p_{f,i} - R(\phi_{o,i})
c_i(\xi_i)`); the figures use finger 1, which equals every other finger while the closure holds.

Only the Agg canvas is used (:class:`matplotlib.figure.Figure` with the Agg canvas of
:mod:`dexik.plot_canvas`, which renders each text string once for all the figures and writes the
PNGs; pyplot is never imported, so no window opens and no global figure state is touched); the
GIF is written by Pillow through matplotlib's ``PillowWriter`` interface, only the changed pixels
of each frame after the first. A run's figures take about 1.5 s of CPU time
(``benchmarks/FIGURES.md``).
"""

from __future__ import annotations

import gc
import logging
import math
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import Collection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from matplotlib.ticker import LogFormatterSciNotation
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

from dexik._types import FloatArray
from dexik.exceptions import ModelError
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.surface import PlanarCircle, PlanarLine, Plane, Sphere, Surface
from dexik.plot_canvas import new_figure as new_canvas_figure
from dexik.plot_canvas import write_png
from dexik.simulate import TimeHistory
from dexik.tasks.activation import Constant, GainLaw, Saturating
from dexik.tasks.task import FunctionTask
from dexik.trajectory import Trajectory

log = logging.getLogger(__name__)

__all__ = [
    "DPI",
    "FigureSelection",
    "GainLawSpec",
    "HandGeometry",
    "SignalFigure",
    "contact_coordinates",
    "default_styles",
    "desired_path",
    "figure_contacts",
    "figure_gains",
    "figure_path",
    "figure_pose_error",
    "figure_residuals",
    "figure_signal",
    "figure_signals_grid",
    "figure_snapshots",
    "gain_laws_from_tasks",
    "hand_geometry",
    "object_outline",
    "object_path",
    "object_wireframe",
    "plot_comparison",
    "plot_run",
    "write_motion_gif",
]

DPI = 110
TIME_LABEL = "time t [s]"
#: at most this many states are evaluated for a path (subsampled evenly, last one kept)
MAX_PATH_POINTS = 800
#: time series are drawn thinned to the extremes of this many runs of samples (:func:`_minmax`)
MAX_LINE_BUCKETS = 1000
#: frames of ``motion.gif`` (states evenly subsampled, first and last kept) and their rate: 48
#: frames at 8 per second, a 6 s animation (80 at 10 fps before: the frames are most of the
#: GIF's time, and the GIF about a third of a run's figures)
GIF_FRAMES = 48
GIF_FPS = 8
#: colours of the GIF's palette (from its first frame); one more index marks unchanged pixels
GIF_COLORS = 127
#: PNG compression (zlib level): 1 writes a case-study run's figures several times faster than
#: matplotlib's default 6, for files about a third larger
PNG_COMPRESSION = 1

GainLawSpec = tuple[Callable[[float], float], tuple[float, float], str]
"""``(law, (v_min, v_max), label of v)``: a gain law and the range of its variable to plot."""


@dataclass(frozen=True)
class SignalFigure:
    """A figure of one recorded signal with horizontal reference lines ``(value, label)``."""

    filename: str
    signal: str
    title: str
    ylabel: str
    references: tuple[tuple[float, str], ...] = ()


def _references(item: Mapping[str, Any]) -> tuple[tuple[float, str], ...]:
    return tuple((float(r["value"]), str(r.get("label", ""))) for r in item.get("references", ()))


@dataclass(frozen=True)
class FigureSelection:
    """The figures a configuration declares beyond the generic ones, read from its resolved
    data (``Experiment.resolved``; the case study's in ``configs/bar_*.yaml``):

    - ``outputs.signal_figures``: a list of ``{file, signal, title, ylabel, references}``, one
      :class:`SignalFigure` each (``references``: a list of ``{value, label}``, horizontal
      lines); in a comparison each is also drawn as ``<file stem>_comparison.png``;
    - ``system.object.shape`` ``{type: bar, length, thickness}``: the object's outline, a
      ``length x thickness`` rectangle centred on the object frame (else the outline comes from
      the contact surfaces, :func:`object_outline`).
    """

    signal_figures: tuple[SignalFigure, ...] = ()
    outline: FloatArray | None = None

    @classmethod
    def from_resolved(cls, resolved: Mapping[str, Any] | None) -> FigureSelection:
        if not resolved:
            return cls()
        outputs = resolved.get("outputs") or {}
        figures = tuple(
            SignalFigure(
                str(item["file"]),
                str(item["signal"]),
                str(item.get("title") or item["signal"]),
                str(item.get("ylabel") or item["signal"]),
                _references(item),
            )
            for item in outputs.get("signal_figures", ())
        )
        shape = ((resolved.get("system") or {}).get("object") or {}).get("shape") or {}
        outline = None
        if shape.get("type") == "bar":
            outline = _bar_rectangle(float(shape["length"]), float(shape["thickness"]))
        return cls(figures, outline)

    @property
    def run_files(self) -> tuple[str, ...]:
        """The files of the declared signal figures in a run folder."""
        return tuple(f.filename for f in self.signal_figures)

    @property
    def comparison_files(self) -> tuple[str, ...]:
        """The files of the declared signal figures in a comparison folder."""
        return tuple(_comparison_name(f.filename) for f in self.signal_figures)


def _comparison_name(filename: str) -> str:
    return filename.replace(".png", "_comparison.png")


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def _layout(
    fig: Figure,
    *,
    right: float = 0.25,
    bottom: float = 0.6,
    legend_bottom: float = 0.0,
    three_d: bool = False,
) -> None:
    """Place the subplots with margins fixed in inches (instead of ``tight_layout``, which
    measures every tick label and cost two thirds of the drawing time): 0.95 in on the left for
    the y tick labels and label, ``right``, ``bottom`` (plus ``legend_bottom`` for a figure
    legend below), 0.3 in on top plus 0.35 in for a suptitle and 0.3 in for axes titles; between
    rows 0.75 in (the x label and the next title), between columns 1.0 in."""
    w, h = fig.get_size_inches()
    specs = [spec for ax in fig.axes if (spec := ax.get_subplotspec()) is not None]
    if not specs:
        return
    nrows, ncols = specs[0].get_gridspec().get_geometry()
    axes = fig.axes
    titled = any(ax.get_title() for ax in axes)
    top = (
        0.3
        + (0.35 if getattr(fig, "_suptitle", None) is not None else 0.0)
        + (0.3 if titled else 0.0)
    )
    left = 0.4 if three_d else 0.95
    bottom = bottom + legend_bottom
    row_gap = 0.45 if three_d else 0.75 + (0.3 if titled and nrows > 1 else 0.0)
    col_gap = 0.5 if three_d else 1.0
    avail_h = max(h - top - bottom, 0.5)
    avail_w = max(w - left - right, 0.5)
    axes_h = max((avail_h - (nrows - 1) * row_gap) / nrows, 0.3)
    axes_w = max((avail_w - (ncols - 1) * col_gap) / ncols, 0.3)
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        bottom=bottom / h,
        top=1 - top / h,
        hspace=row_gap / axes_h,
        wspace=col_gap / axes_w,
    )


def _new_figure(width: float, height: float, dpi: float = DPI) -> Figure:
    """A figure on the Agg canvas that renders every text string once (:mod:`dexik.plot_canvas`:
    the same tick labels are laid out and rasterized once for all the figures)."""
    return new_canvas_figure(width, height, dpi)


def _convex_hull(points: FloatArray) -> FloatArray:
    """Counter-clockwise convex hull of 2-D points (monotone chain); (k, 2)."""
    pts = sorted({(round(float(p[0]), 12), round(float(p[1]), 12)) for p in points})
    if len(pts) < 3:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _bar_rectangle(length: float, thickness: float) -> FloatArray:
    a, b = 0.5 * length, 0.5 * thickness
    return np.array([[-a, -b], [a, -b], [a, b], [-a, b]])


def _surface_samples(surface: Surface) -> FloatArray | None:
    """Points of a planar surface over its chart bounds (None if the bounds are not finite)."""
    lo, hi = float(surface.lower[0]), float(surface.upper[0])
    if isinstance(surface, PlanarCircle) and not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -math.pi, math.pi
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    count = 2 if isinstance(surface, PlanarLine) else 64
    return np.array([surface.point(np.array([u])) for u in np.linspace(lo, hi, count)])


def surface_wireframe(surface: Surface, lines: int = 8, samples: int = 25) -> list[FloatArray]:
    """Polylines (k, 3) of a spatial surface in the object frame, for the snapshots.

    A :class:`~dexik.kinematics.surface.Sphere` is drawn whole (meridians and parallels, whatever
    its chart bounds: the object is the ball); another surface with finite chart bounds as the
    lines of its chart grid, ``c(u, v_j)`` and ``c(u_i, v)``; an unbounded one not at all."""
    if isinstance(surface, Sphere):
        lon = np.linspace(-math.pi, math.pi, 2 * samples)
        lat = np.linspace(-math.pi / 2, math.pi / 2, samples)
        out = []
        for u in np.linspace(-math.pi, math.pi, lines, endpoint=False):
            out.append(np.array([surface.point(np.array([u, v])) for v in lat]))
        for v in np.linspace(-math.pi / 2, math.pi / 2, lines // 2 + 2)[1:-1]:
            out.append(np.array([surface.point(np.array([u, v])) for u in lon]))
        return out
    lo, hi = np.asarray(surface.lower, dtype=float), np.asarray(surface.upper, dtype=float)
    if lo.size != 2 or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return []
    us, vs = np.linspace(lo[0], hi[0], samples), np.linspace(lo[1], hi[1], samples)
    out = [
        np.array([surface.point(np.array([u, v])) for v in vs])
        for u in np.linspace(lo[0], hi[0], lines)
    ]
    out += [
        np.array([surface.point(np.array([u, v])) for u in us])
        for v in np.linspace(lo[1], hi[1], lines)
    ]
    return out


def object_outline(model: GraspModel) -> FloatArray | None:
    """The object's outline in the object frame, a closed polygon (k, 2) (planar models).

    The convex hull of the contact surfaces sampled over their finite chart bounds: for the case
    study's bar faces ``c(xi) = [xi, +-h/2]``, ``|xi| <= 0.8``, the rectangle 1.6 x 0.1 centred on
    the object origin. None when the surfaces are unbounded (a configuration may declare the
    object's shape: :class:`FigureSelection`).
    """
    if not model.planar:
        raise ModelError(f"object outline: grasp {model.name!r} is spatial; outlines are planar")
    samples = [s for s in (_surface_samples(c.surface) for c in model.contacts) if s is not None]
    if samples:
        hull = _convex_hull(np.vstack(samples))
        if hull.shape[0] >= 3:
            return hull
    log.debug("object outline: surfaces of %r are unbounded; no outline drawn", model.name)
    return None


@dataclass
class HandGeometry:
    """What a snapshot draws, in the world frame (d = 2 planar, 3 spatial).

    ``links[k]`` is the polyline of the k-th fingertip frame of the hand (``link_names[k]``:
    ``"finger <contact> (<frame>)"``, or the frame's name if no contact uses it): the origins of the joints on
    its path from the root (forward kinematics, eq. 1), then the frame's origin. ``tips`` are the
    fingertips of the contacts (``tip_names`` the contact names). The object pose
    (``object_origin``, ``object_rotation``) is the one computed through finger 1; ``outline`` is
    the object outline placed at that pose (planar only)."""

    links: list[FloatArray]
    link_names: list[str]
    tips: FloatArray
    tip_names: list[str]
    object_origin: FloatArray
    object_rotation: FloatArray
    outline: FloatArray | None
    #: spatial: the object's contact surfaces as polylines, placed at the object pose
    wireframe: list[FloatArray] = field(default_factory=list)

    def points(self) -> FloatArray:
        """Every point drawn (for the axis limits)."""
        parts = [*self.links, self.tips, self.object_origin.reshape(1, -1), *self.wireframe]
        if self.outline is not None:
            parts.append(self.outline)
        return np.vstack(parts)


def _object_pose_through(
    model: GraspModel, frames: Mapping[str, FloatArray], x: FloatArray, i: int = 0
) -> tuple[FloatArray, FloatArray]:
    """``(o_o,i, R_o,i)`` of eq. (9) through finger i, without the Jacobians (zero J6)."""
    contact = model.contacts[i]
    zero_jacobian = np.zeros((6, model.n_joints))
    cs = contact.evaluate(frames[contact.frame], zero_jacobian, x[model.contact_slices[i]])
    return np.asarray(cs.o_o, dtype=float), np.asarray(cs.R_o, dtype=float)


def object_wireframe(model: GraspModel) -> list[FloatArray]:
    """The polylines (k, 3) of every distinct contact surface of a spatial model in the object
    frame (:func:`surface_wireframe`), what :func:`hand_geometry` places at the object pose;
    computed once for all the snapshots and frames of a run (sampling a sphere's wireframe
    point by point cost 7 ms a state, a third of the 3-D GIF's time)."""
    seen: set[int] = set()
    wire: list[FloatArray] = []
    for c in model.contacts:
        if id(c.surface) in seen:
            continue
        seen.add(id(c.surface))
        wire += surface_wireframe(c.surface)
    return wire


def hand_geometry(
    model: GraspModel,
    x: FloatArray,
    *,
    outline: FloatArray | None = None,
    wireframe: Sequence[FloatArray] | None = None,
) -> HandGeometry:
    """The geometry of a snapshot at state ``x`` (see :class:`HandGeometry`).

    ``outline`` (planar): the object outline in the object frame, default :func:`object_outline`.
    ``wireframe`` (spatial): the object's polylines in the object frame, default
    :func:`object_wireframe`.
    """
    x = model.check_x(x)
    kin = model.hand.forward(x[: model.n_joints])
    d = 2 if model.planar else 3
    contact_of = {c.frame: c.name for c in model.contacts}
    links, names = [], []
    for frame in model.hand.frames:
        chain = model.hand.frame_chain[frame.name]
        pts = [kin.joint_transforms[k][:d, 3] for k in chain]
        pts.append(kin.frame_transforms[frame.name][:d, 3])
        links.append(np.array(pts))
        names.append(
            f"finger {contact_of[frame.name]} ({frame.name})"
            if frame.name in contact_of
            else frame.name
        )
    tips = np.array([kin.frame_transforms[c.frame][:d, 3] for c in model.contacts])
    origin, R = _object_pose_through(model, kin.frame_transforms, x)
    placed = None
    wire: list[FloatArray] = []
    if model.planar:
        shape = object_outline(model) if outline is None else np.asarray(outline, dtype=float)
        placed = None if shape is None else shape @ R.T + origin
    else:
        local = object_wireframe(model) if wireframe is None else wireframe
        wire = [line @ R.T + origin for line in local]
    return HandGeometry(
        links=links,
        link_names=names,
        tips=tips,
        tip_names=[c.name for c in model.contacts],
        object_origin=origin,
        object_rotation=R,
        outline=placed,
        wireframe=wire,
    )


def _subsample(n: int, max_points: int | None) -> NDArray[np.intp]:
    if max_points is None or n <= max_points:
        return np.arange(n, dtype=np.intp)
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(np.intp))
    return idx


def _minmax(
    t: FloatArray, y: FloatArray, buckets: int = MAX_LINE_BUCKETS
) -> tuple[FloatArray, FloatArray]:
    """``(t, y)`` thinned for drawing: split into ``buckets`` runs of samples and keep, in time
    order, the first, the smallest, the largest and the last sample of each, so that every
    extreme (and so the drawn line at any resolution up to ``buckets`` pixels) is kept; NaN
    samples are kept as gaps. A line of 44 001 samples becomes at most ``4 buckets`` points."""
    n = t.shape[0]
    buckets = max(int(buckets), 1)
    if n <= 4 * buckets or y.shape[0] != n:
        return t, y
    edges = np.linspace(0, n, buckets + 1).astype(np.intp)
    starts, sizes = edges[:-1], np.diff(edges)
    nan = np.isnan(y)
    keep = [starts, edges[1:] - 1, np.flatnonzero(nan)]
    for fill, reduce in ((np.inf, np.minimum), (-np.inf, np.maximum)):
        filled = np.where(nan, fill, y)
        extreme = reduce.reduceat(filled, starts)
        hits = np.flatnonzero(filled == np.repeat(extreme, sizes))
        bucket = np.searchsorted(edges, hits, side="right") - 1
        keep.append(hits[np.unique(bucket, return_index=True)[1]])  # the first hit per bucket
    idx = np.unique(np.concatenate(keep))
    return t[idx], y[idx]


def _thin_lines(fig: Figure) -> None:
    """Thin every long time series drawn in ``fig`` (a 2-D line without markers whose x grows)
    to the pixel columns of its axes with :func:`_minmax`, just before the figure is written:
    every extreme of every pixel column stays (a peak like q3's maximum is drawn where it is),
    and a line of 44 001 samples costs the drawing of a few thousand points."""
    width_px = fig.get_figwidth() * DPI
    for ax in fig.axes:
        if getattr(ax, "name", "") == "3d":
            continue
        columns = max(math.ceil(ax.get_position().width * width_px), 1)
        for line in ax.get_lines():
            if line.get_marker() not in (None, "", " ", "None", "none"):
                continue
            x = np.asarray(line.get_xdata(), dtype=float)
            y = np.asarray(line.get_ydata(), dtype=float)
            if x.ndim != 1 or x.shape != y.shape or x.size <= 4 * columns:
                continue
            if not np.all(np.diff(x) >= 0):
                continue
            line.set_data(*_minmax(x, y, columns))


def object_path(
    history: TimeHistory, model: GraspModel, *, max_points: int | None = MAX_PATH_POINTS
) -> tuple[FloatArray, FloatArray]:
    """The actual object path through finger 1: ``(t (k,), poses (k, 3))``.

    Planar rows are ``(x, y, phi)``; spatial rows the origin ``(x, y, z)``. At most ``max_points``
    states are evaluated, evenly subsampled (the first and last kept)."""
    _check_history(history, model)
    idx = _subsample(history.steps, max_points)
    out = np.empty((idx.size, 3))
    for row, k in enumerate(idx):
        x = history.states[k]
        kin = model.hand.forward(x[: model.n_joints])
        o, R = _object_pose_through(model, kin.frame_transforms, x)
        if model.planar:
            out[row] = (o[0], o[1], math.atan2(float(R[1, 0]), float(R[0, 0])))
        else:
            out[row] = o
    if model.planar and out.shape[0] > 1:
        out[:, 2] = np.unwrap(out[:, 2])
    return history.time[idx].copy(), out


def desired_path(trajectory: Trajectory, times: FloatArray) -> FloatArray:
    """The desired pose at ``times``: planar rows ``(x, y, phi)``, spatial rows the position."""
    rows = []
    for t in times:
        pose, _ = trajectory.sample(float(t))
        if isinstance(pose, tuple):
            rows.append(np.asarray(pose[0], dtype=float)[:3])
        else:
            rows.append(np.asarray(pose, dtype=float)[:3])
    return np.array(rows).reshape(len(rows), 3)


@dataclass
class ContactCoordinate:
    """One chart coordinate of one contact over time (``varying`` False: a constant)."""

    contact: str
    label: str
    values: FloatArray
    varying: bool
    unit: str
    bounds: tuple[float, float]


def _surface_unit(surface: Surface, k: int) -> str:
    if isinstance(surface, PlanarLine | Plane):
        return "m"
    if isinstance(surface, PlanarCircle):
        return "rad"
    return "chart units"


def contact_coordinates(history: TimeHistory, model: GraspModel) -> list[ContactCoordinate]:
    """Every chart coordinate xi of every contact over the run (planar: ``ξ_i``; spatial: ``u_i``,
    ``v_i``): from the state where the contact slides (point contact), else the constant."""
    _check_history(history, model)
    out = []
    for c, sl in zip(model.contacts, model.contact_slices, strict=True):
        eta = history.states[:, sl]
        xi = np.tile(c.xi0, (history.steps, 1))
        xi[:, c.xi_mask] = eta[:, c.n_theta :]
        names = ["ξ"] if c.surface.dim == 1 else ["u", "v"]
        for k, sym in enumerate(names):
            out.append(
                ContactCoordinate(
                    contact=c.name,
                    label=f"{sym}_{c.name}",
                    values=xi[:, k].copy(),
                    varying=bool(c.xi_mask[k]),
                    unit=_surface_unit(c.surface, k),
                    bounds=(float(c.surface.lower[k]), float(c.surface.upper[k])),
                )
            )
    return out


def _check_history(history: TimeHistory, model: GraspModel) -> None:
    if history.states.ndim != 2 or history.states.shape[1] != model.n_variables:
        raise ModelError(
            f"plots: the history's states have shape {history.states.shape}, but grasp "
            f"{model.name!r} has {model.n_variables} variables"
        )


# ---------------------------------------------------------------------------------------------
# Styling helpers
# ---------------------------------------------------------------------------------------------


_SUPERSCRIPT = str.maketrans("0123456789-+", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺")
_MATH_POWER = re.compile(r"^\$\\mathdefault\{(?:(.+?)\\times)?10\^\{(.+?)\}\}\$$")


class _PlainLogFormatter(LogFormatterSciNotation):
    """matplotlib's log-axis labels (the same ticks labelled, ``10^k`` and ``m x 10^k``), written
    with Unicode superscripts (``10⁻¹⁶``, ``2×10⁻³``) instead of mathtext: parsing mathtext cost
    about 20 ms per label, most of the residual figure's drawing time."""

    def __call__(self, x: float, pos: int | None = None) -> str:
        text = str(super().__call__(x, pos))
        match = _MATH_POWER.match(text)
        if match is None:
            return text
        mantissa, power = match.groups()
        head = f"{mantissa}×" if mantissa else ""
        return f"{head}10{power.translate(_SUPERSCRIPT)}"


def _plain_log_labels(ax: Axes) -> None:
    """Label a log y axis without mathtext (:class:`_PlainLogFormatter`)."""
    ax.yaxis.set_major_formatter(_PlainLogFormatter())
    ax.yaxis.set_minor_formatter(_PlainLogFormatter(labelOnlyBase=False))


def _finish(ax: Axes, *, xlabel: str, ylabel: str, title: str | None = None) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        # a fixed y: matplotlib otherwise measures the top axis' ticks to place every title
        ax.set_title(title, y=1.0, pad=6.0)
    ax.grid(True, alpha=0.35)


def _legend(ax: Axes, **kwargs: Any) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", **kwargs)


def _title(base: str, label: str | None) -> str:
    return base if not label else f"{base} — {label}"


def _finger_color(k: int) -> str:
    return f"C{k % 10}"


def _limits(points: FloatArray, margin: float = 0.08) -> list[tuple[float, float]]:
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    span = max(float(np.max(hi - lo)), 1e-6)
    pad = margin * span
    return [(float(a) - pad, float(b) + pad) for a, b in zip(lo, hi, strict=True)]


def _cube_limits(points: FloatArray) -> list[tuple[float, float]]:
    lims = _limits(points)
    half = max(0.5 * (b - a) for a, b in lims)
    return [(0.5 * (a + b) - half, 0.5 * (a + b) + half) for a, b in lims]


def _save(fig: Figure, path: Path, written: list[Path]) -> None:
    """Write ``fig`` as a PNG at :data:`DPI`, its time series thinned (:func:`_thin_lines`).

    A figure of :func:`_new_figure` (at :data:`DPI`) is drawn once on its canvas and its
    pixels are written by :func:`dexik.plot_canvas.write_png` (rows unfiltered): half the time
    of ``savefig``, which has Pillow choose among five row filters for every row."""
    _thin_lines(fig)
    canvas = fig.canvas
    if isinstance(canvas, FigureCanvasAgg) and fig.dpi == DPI:
        canvas.draw()
        write_png(path, canvas.buffer_rgba(), DPI, PNG_COMPRESSION)
    else:
        fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESSION})
    written.append(path)
    log.info("wrote %s", path)


@contextmanager
def _one_collection() -> Iterator[None]:
    """Python's cyclic garbage collector paused while figures are drawn, then one collection of
    the youngest generation, which holds every object made meanwhile (the figures' reference
    cycles are freed there). matplotlib makes some 10^5 objects for a run's figures; the
    collector, run every 700 allocations, went through them and through every older object
    again and again: about a tenth of the drawing time. Nothing changes if the collector was
    already off."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.collect(0)


def _nearest_index(times: FloatArray, t: float) -> int:
    return int(np.argmin(np.abs(times - t)))


# ---------------------------------------------------------------------------------------------
# Figures of one run
# ---------------------------------------------------------------------------------------------


def _draw_planar(
    ax: Axes, geo: HandGeometry, *, legend_handles: list[Any] | None = None
) -> tuple[list[Line2D], Line2D, Polygon | None]:
    lines = []
    for k, (pts, name) in enumerate(zip(geo.links, geo.link_names, strict=True)):
        (line,) = ax.plot(
            pts[:, 0], pts[:, 1], "-o", color=_finger_color(k), lw=2.2, ms=3.5, label=name
        )
        lines.append(line)
    bases = np.array([pts[0] for pts in geo.links]).reshape(-1, 2)
    ax.plot(bases[:, 0], bases[:, 1], "s", color="0.2", ms=6, ls="none")  # one artist for all
    (tips,) = ax.plot(geo.tips[:, 0], geo.tips[:, 1], "o", mfc="white", mec="k", ms=6, zorder=5)
    patch = None
    if geo.outline is not None:
        patch = Polygon(geo.outline, closed=True, fc="0.82", ec="0.25", lw=1.2, zorder=1)
        ax.add_patch(patch)
    if legend_handles is not None:
        legend_handles.extend(lines)
        if patch is not None:
            legend_handles.append(Polygon(np.zeros((3, 2)), fc="0.82", ec="0.25", label="object"))
        legend_handles.append(
            Line2D([], [], ls="none", marker="o", mfc="white", mec="k", label="fingertips")
        )
    return lines, tips, patch


def _line3d(ax: Any, pts: FloatArray, **kwargs: Any) -> Any:
    """A 3-D line through the rows of ``pts`` (k, 3) added to ``ax`` without rescaling it (what
    ``Axes3D.plot`` does after each line)."""
    from mpl_toolkits.mplot3d.art3d import Line3D

    artist = Line3D(pts[:, 0], pts[:, 1], pts[:, 2], **kwargs)
    ax.add_line(artist)
    return artist


@dataclass
class _SpatialArtists:
    """The artists of one 3-D snapshot (:func:`_draw_spatial`): a line per finger (the legend's
    handles), the fingertips, the object origin, and two collections: the object frame's three
    axes and the object's wireframe (one artist each instead of a line per axis and per wire:
    a 3-D line costs its projection and draw, about 0.5 ms, however few points it has)."""

    links: list[Any]
    tips: Any
    origin: Any
    frame: Any
    wire: Any | None

    def moving(self) -> list[Any]:
        """Every artist that a GIF frame redraws, in drawing order."""
        out = [*self.links, self.tips, self.origin, self.frame]
        return out if self.wire is None else [*out, self.wire]


def _frame_segments(geo: HandGeometry, scale: float) -> FloatArray:
    """The object frame's axes as three segments (3, 2, 3), of length 0.15 ``scale``."""
    o = geo.object_origin
    ends = o + 0.15 * scale * geo.object_rotation.T
    return np.stack([np.broadcast_to(o, (3, 3)), ends], axis=1)


def _draw_spatial(ax: Any, geo: HandGeometry, scale: float) -> _SpatialArtists:
    """Draw a 3-D snapshot into ``ax`` without autoscaling (the callers set the limits): lines
    added with ``add_line`` and collections with ``autolim=False``, since every ``Axes3D.plot``
    call rescales the three axes (a third of the 3-D snapshots' time)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    def line(pts: FloatArray, **kw: Any) -> Any:
        return _line3d(ax, pts, **kw)

    links = [
        line(pts, color=_finger_color(k), lw=2, marker="o", ms=3, label=name)
        for k, (pts, name) in enumerate(zip(geo.links, geo.link_names, strict=True))
    ]
    tips = line(geo.tips, marker="o", mfc="white", mec="k", ls="none")
    origin = line(
        geo.object_origin.reshape(1, 3),
        marker="*",
        color="k",
        ms=10,
        ls="none",
        label="object origin",
    )
    frame = Line3DCollection(list(_frame_segments(geo, scale)), colors=["r", "g", "b"], lw=1.5)
    ax.add_collection3d(frame, autolim=False)
    wire = None
    if geo.wireframe:
        wire = Line3DCollection(list(geo.wireframe), colors="0.6", lw=0.6, alpha=0.7)
        ax.add_collection3d(wire, autolim=False)
    return _SpatialArtists(links, tips, origin, frame, wire)


def _update_spatial(artists: _SpatialArtists, geo: HandGeometry, scale: float) -> None:
    """Move the artists of :func:`_draw_spatial` to the geometry ``geo``."""
    for artist, pts in zip(artists.links, geo.links, strict=True):
        artist.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
    artists.tips.set_data_3d(geo.tips[:, 0], geo.tips[:, 1], geo.tips[:, 2])
    o = geo.object_origin
    artists.origin.set_data_3d([o[0]], [o[1]], [o[2]])
    artists.frame.set_segments(list(_frame_segments(geo, scale)))
    if artists.wire is not None:
        artists.wire.set_segments(list(geo.wireframe))


def _default_snapshot_times(history: TimeHistory, count: int = 6) -> list[float]:
    if history.steps == 0:
        return []
    t0, t1 = float(history.time[0]), float(history.time[-1])
    return [float(t) for t in np.linspace(t0, t1, min(count, history.steps))]


def figure_snapshots(
    history: TimeHistory,
    model: GraspModel,
    *,
    times: Sequence[float] | None = None,
    trajectory: Trajectory | None = None,
    path: tuple[FloatArray, FloatArray] | None = None,
    outline: FloatArray | None = None,
    label: str | None = None,
) -> Figure | None:
    """Fig. 3: the hand and the object at ``times`` (default: six instants evenly spread), one
    panel each, the desired path (if ``trajectory``) and the actual path so far in the background."""
    times = _default_snapshot_times(history) if times is None else list(times)
    if not times:
        log.info("fig3: skipped, the history has no states")
        return None
    idx = [_nearest_index(history.time, t) for t in times]
    wire = None if model.planar else object_wireframe(model)
    geos = [hand_geometry(model, history.states[k], outline=outline, wireframe=wire) for k in idx]
    if path is None:
        path = object_path(history, model)
    t_path, p_path = path
    desired = None if trajectory is None else desired_path(trajectory, t_path)
    n = len(geos)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    d = 2 if model.planar else 3
    extent = [np.vstack([g.points() for g in geos]), p_path[:, :d]]
    if desired is not None:
        extent.append(desired[:, :d])
    pts = np.vstack(extent)
    handles: list[Any] = []
    if model.planar:
        fig = _new_figure(4.3 * ncols, 3.7 * nrows + 0.5)
        (xlim, ylim) = _limits(pts)
        for j, (k, geo) in enumerate(zip(idx, geos, strict=True)):
            ax = fig.add_subplot(nrows, ncols, j + 1)
            if desired is not None:
                ax.plot(
                    desired[:, 0], desired[:, 1], "--", color="0.55", lw=1, label="desired path"
                )
            upto = t_path <= history.time[k] + 1e-12
            ax.plot(p_path[upto, 0], p_path[upto, 1], "-", color="k", lw=1, label="object path")
            _draw_planar(ax, geo, legend_handles=handles if j == 0 else None)
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal", adjustable="box")
            _finish(
                ax,
                xlabel="x [m]" if j + ncols >= n else "",
                ylabel="y [m]" if j % ncols == 0 else "",
                title=f"t = {history.time[k]:.2f} s",
            )
            if j == 0:
                handles.extend(ax.get_lines()[: (2 if desired is not None else 1)])
    else:
        fig = _new_figure(4.3 * ncols, 4.0 * nrows + 0.5)
        lims = _cube_limits(pts)
        scale = lims[0][1] - lims[0][0]
        for j, (k, geo) in enumerate(zip(idx, geos, strict=True)):
            ax3 = fig.add_subplot(nrows, ncols, j + 1, projection="3d")
            if desired is not None:
                _line3d(ax3, desired, ls="--", color="0.55", lw=1)
            artists = _draw_spatial(ax3, geo, scale)
            if j == 0:
                handles.extend([*artists.links, artists.tips, artists.origin])
            ax3.set_xlim(*lims[0])
            ax3.set_ylim(*lims[1])
            ax3.set_zlim(*lims[2])
            ax3.set_box_aspect((1, 1, 1))
            ax3.set_xlabel("x [m]")
            ax3.set_ylabel("y [m]")
            ax3.set_zlabel("z [m]")
            ax3.set_title(f"t = {history.time[k]:.2f} s")
    fig.suptitle(_title("Fig. 3 — snapshots of the hand and the object", label))
    labelled = [h for h in handles if h.get_label() and not h.get_label().startswith("_")]
    fig.legend(handles=labelled, loc="lower center", ncol=min(len(labelled), 7), fontsize="small")
    _layout(fig, legend_bottom=0.45, three_d=not model.planar)
    return fig


def figure_path(
    history: TimeHistory,
    model: GraspModel,
    *,
    trajectory: Trajectory | None = None,
    path: tuple[FloatArray, FloatArray] | None = None,
    label: str | None = None,
) -> Figure:
    """Fig. 4: the object path, desired (``trajectory``, if given) and actual (through finger 1),
    in the plane (or in 3-D) and per component over time."""
    t, p = object_path(history, model) if path is None else path
    desired = None if trajectory is None else desired_path(trajectory, t)
    fig = _new_figure(11, 5.2)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.25, 1))
    comps = ("x [m]", "y [m]", "φ [rad]") if model.planar else ("x [m]", "y [m]", "z [m]")
    if model.planar:
        ax = fig.add_subplot(grid[:, 0])
        if desired is not None:
            ax.plot(desired[:, 0], desired[:, 1], "--", color="k", lw=1.5, label="desired")
        ax.plot(p[:, 0], p[:, 1], "-", color="C0", lw=1.5, label="actual (through finger 1)")
        ax.plot(p[0, 0], p[0, 1], "o", color="C2", label="start")
        ax.plot(p[-1, 0], p[-1, 1], "s", color="C3", label="end")
        ax.set_aspect("equal", adjustable="datalim")
        _finish(ax, xlabel="x [m]", ylabel="y [m]", title="object path in the plane")
        _legend(ax)
    else:
        ax3: Any = fig.add_subplot(grid[:, 0], projection="3d")
        if desired is not None:
            ax3.plot(desired[:, 0], desired[:, 1], desired[:, 2], "--", color="k", label="desired")
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="C0", label="actual (through finger 1)")
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
        ax3.set_title("object path")
        ax3.legend(fontsize="small")
    for k, name in enumerate(comps):
        axk = fig.add_subplot(grid[k, 1])
        if desired is not None:
            axk.plot(t, desired[:, k], "--", color="k", lw=1.2, label="desired")
        axk.plot(t, p[:, k], "-", color="C0", lw=1.2, label="actual")
        _finish(axk, xlabel=TIME_LABEL if k == 2 else "", ylabel=name)
        if k == 0:
            _legend(axk, loc="best")
    fig.suptitle(_title("Fig. 4 — object path", label))
    _layout(fig)
    return fig


def _law_description(law: Callable[[float], float]) -> str:
    describe = getattr(law, "describe", None)
    if callable(describe):
        try:
            return str(describe())
        except Exception:  # pragma: no cover - a user law with a broken describe
            return ""
    return ""


def figure_gains(
    history: TimeHistory,
    gain_laws: Mapping[str, GainLawSpec] | None = None,
    *,
    label: str | None = None,
) -> Figure | None:
    """Fig. 5: each gain law ``k(v)`` over its variable range (top row) and the gains recorded
    over time (bottom). With ``gain_laws`` only those tasks' gains are drawn over time; without,
    every gain that varies during the run (else every gain)."""
    laws = dict(gain_laws or {})
    gains = {k.removeprefix("gain."): v for k, v in history.gains.items()}
    if laws:
        shown = {k: gains[k] for k in laws if k in gains}
    else:
        varying = {k: v for k, v in gains.items() if np.nanmax(v) - np.nanmin(v) > 0}
        shown = varying or gains
    if not laws and not shown:
        log.info("fig5: skipped, no gain laws given and no gains recorded")
        return None
    ncols = max(len(laws), 1)
    fig = _new_figure(max(3.6 * ncols, 8.0), 7.0 if laws else 4.0)
    nrows = 2 if laws and shown else 1
    grid = fig.add_gridspec(nrows, ncols)
    colors = {name: _finger_color(k) for k, name in enumerate(sorted(set(laws) | set(shown)))}
    for j, (name, (law, (v0, v1), vlabel)) in enumerate(laws.items()):
        ax = fig.add_subplot(grid[0, j])
        v = np.linspace(float(v0), float(v1), 400)
        k = np.array([float(law(float(u))) for u in v])
        ax.plot(v, k, color=colors[name], lw=2, label=_law_description(law) or name)
        _finish(ax, xlabel=vlabel, ylabel="gain k [1/s]", title=name)
        _legend(ax, loc="best")
    if shown:
        ax = fig.add_subplot(grid[nrows - 1, :])
        for name, values in shown.items():
            ax.plot(history.time, values, color=colors[name], lw=1.5, label=name)
        _finish(ax, xlabel=TIME_LABEL, ylabel="gain k [1/s]", title="gains over time")
        _legend(ax, loc="best")
    else:
        log.info("fig5: no gains recorded for %s; drawing the laws only", list(laws))
    fig.suptitle(_title("Fig. 5 — gain laws and gains of the secondary tasks", label))
    _layout(fig)
    return fig


def figure_pose_error(history: TimeHistory, *, label: str | None = None) -> Figure | None:
    """Fig. 6: the mean over the fingers of the object pose-error norms ``||e_i||``."""
    if "pose_error" not in history.residuals:
        log.info("fig6: skipped, the history has no 'pose_error' (no object pose task)")
        return None
    fig = _new_figure(8, 4)
    ax = fig.add_subplot()
    ax.plot(
        history.time,
        history.residuals["pose_error"],
        color="C0",
        lw=1.5,
        label="pose error",
    )
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    _finish(
        ax,
        xlabel=TIME_LABEL,
        ylabel="mean over fingers of ‖e_i‖ [m, rad]",
        title=_title("Fig. 6 — object pose error", label),
    )
    _legend(ax)
    _layout(fig)
    return fig


def figure_signal(
    history: TimeHistory, spec: SignalFigure, *, label: str | None = None
) -> Figure | None:
    """One recorded signal over time with the horizontal reference lines of ``spec``."""
    if spec.signal not in history.signals:
        log.info("%s: skipped, the history has no signal %r", spec.filename, spec.signal)
        return None
    fig = _new_figure(8, 4)
    ax = fig.add_subplot()
    ax.plot(history.time, history.signals[spec.signal], color="C0", lw=1.6, label=spec.signal)
    for k, (value, text) in enumerate(spec.references):
        ax.axhline(value, color=("C3", "0.4", "C2")[k % 3], ls=":", lw=1.4, label=text)
    _finish(ax, xlabel=TIME_LABEL, ylabel=spec.ylabel, title=_title(spec.title, label))
    _legend(ax, loc="best")
    _layout(fig)
    return fig


def figure_contacts(history: TimeHistory, model: GraspModel, *, label: str | None = None) -> Figure:
    """Fig. 9: the chart coordinate(s) of every contact over time; constants as flat dashed lines,
    the finite ends of the surfaces as dotted grey lines."""
    coords = contact_coordinates(history, model)
    dims = 1 if model.planar else 2
    fig = _new_figure(9.5, 4.2 * dims)
    axes = [fig.add_subplot(dims, 1, k + 1) for k in range(dims)]
    color = {c.name: _finger_color(k) for k, c in enumerate(model.contacts)}
    ends: list[set[float]] = [set() for _ in range(dims)]
    for c in coords:
        k = 0 if c.label.startswith(("ξ", "u")) else 1
        ls = "-" if c.varying else "--"
        text = c.label if c.varying else f"{c.label} (constant)"
        axes[k].plot(history.time, c.values, ls=ls, color=color[c.contact], lw=1.6, label=text)
        ends[k].update(b for b in c.bounds if math.isfinite(b))
    for k, ax in enumerate(axes):
        for j, b in enumerate(sorted(ends[k])):
            ax.axhline(b, color="0.5", ls=":", lw=1, label="surface ends" if j == 0 else None)
        units = {c.unit for c in coords if (0 if c.label.startswith(("ξ", "u")) else 1) == k}
        unit = units.pop() if len(units) == 1 else "chart units"
        name = "ξ" if model.planar else ("u", "v")[k]
        _finish(ax, xlabel=TIME_LABEL, ylabel=f"contact coordinate {name} [{unit}]")
        _legend(ax, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes[0].set_title(
        _title("Fig. 9 — contact coordinates on the object surface", label), y=1.0, pad=6.0
    )
    _layout(fig, right=1.9)
    return fig


def _signal_unit(name: str) -> str:
    """A guess of a generic signal's unit from its name (joints q*, angles theta* in rad; contact
    coordinates xi* and distances d* in m)."""
    low = name.lower()
    if low.startswith(("q", "theta", "phi")):
        return " [rad]"
    if low.startswith(("xi", "d", "x", "y", "z")):
        return " [m]"
    return ""


def figure_signals_grid(history: TimeHistory, *, label: str | None = None) -> Figure | None:
    """Every recorded signal, one panel each (two columns)."""
    names = list(history.signals)
    if not names:
        log.info("fig_signals: skipped, the history has no signals")
        return None
    ncols = 1 if len(names) == 1 else 2
    nrows = math.ceil(len(names) / ncols)
    fig = _new_figure(5.0 * ncols, 2.6 * nrows + 0.4)
    for j, name in enumerate(names):
        ax = fig.add_subplot(nrows, ncols, j + 1)
        ax.plot(history.time, history.signals[name], color=_finger_color(j), lw=1.4)
        _finish(ax, xlabel=TIME_LABEL, ylabel=name + _signal_unit(name), title=name)
    fig.suptitle(_title("recorded signals", label))
    _layout(fig)
    return fig


def figure_residuals(history: TimeHistory, *, label: str | None = None) -> Figure | None:
    """The residual of every priority level, ``residual.<level>``, on a log scale (floored at
    1e-16 so that an exactly met level stays visible)."""
    keys = [k for k in history.residuals if k.startswith("residual.")]
    if not keys:
        log.info("fig_residuals: skipped, the history has no level residuals")
        return None
    fig = _new_figure(8, 4)
    ax = fig.add_subplot()
    for j, key in enumerate(keys):
        values = np.maximum(np.abs(history.residuals[key]), 1e-16)
        ax.semilogy(history.time, values, color=_finger_color(j), lw=1.3, label=key[9:])
    _plain_log_labels(ax)
    _finish(
        ax,
        xlabel=TIME_LABEL,
        ylabel="level residual ‖J_k ẋ − v_k‖ (floored at 1e-16)",
        title=_title("residual of every priority level", label),
    )
    _legend(ax, loc="best")
    _layout(fig)
    return fig


class _FrameClock:
    """The time stamp of a GIF frame, written by Pillow onto the frame in the top left corner of
    the axes (at axes fraction ``(0.02, 0.97)``), in the font and size of the figure's small
    text: about 0.05 ms a frame, where matplotlib lays out a new string in every frame for about
    3 ms (a quarter of the GIF's time)."""

    def __init__(self, ax: Any, fontsize: str = "small") -> None:
        from matplotlib.font_manager import FontProperties, findfont

        self.ax = ax
        self.prop = FontProperties(size=fontsize)
        self.path = findfont(self.prop)
        self.font: ImageFont.FreeTypeFont | None = None
        self.xy = (0.0, 0.0)

    def draw(self, frame: Image.Image, text: str) -> None:
        if self.font is None:  # after the first draw: the axes have their final position
            fig = self.ax.figure
            size = self.prop.get_size_in_points() * fig.dpi / 72.0
            self.font = ImageFont.truetype(self.path, size=size)
            x, y = self.ax.transAxes.transform((0.02, 0.97))
            self.xy = (float(x), float(fig.bbox.height - y))
        ImageDraw.Draw(frame).text(self.xy, text, font=self.font, fill=(0, 0, 0), anchor="lt")


class _BlitPillowWriter(PillowWriter):
    """matplotlib's ``PillowWriter`` fed by blitting: the static background (axes, ticks,
    legend, desired path) is rendered once, and each frame redraws only the moving artists onto
    it, so a frame costs a few milliseconds instead of a full draw. The GIF itself is written by
    :meth:`finish` (Pillow, the changed pixels of each frame)."""

    _frames: list[Image.Image]

    def __init__(
        self, *, fps: int, artists: Sequence[Any], clock: _FrameClock | None = None
    ) -> None:
        super().__init__(fps=fps)
        self._artists = list(artists)
        self._background: Any = None
        self._palette: Image.Image | None = None
        self._clock = clock
        #: the text of the next frame's clock (``clock``)
        self.clock_text = ""

    def setup(self, fig: Figure, outfile: Any, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi=dpi)
        canvas = FigureCanvasAgg(fig) if not isinstance(fig.canvas, FigureCanvasAgg) else fig.canvas
        for artist in self._artists:
            artist.set_animated(True)
        canvas.draw()
        self._background = canvas.copy_from_bbox(fig.bbox)

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        canvas = cast(FigureCanvasAgg, self.fig.canvas)  # attached in setup()
        canvas.restore_region(self._background)
        for artist in self._artists:
            if isinstance(artist, Collection) and hasattr(artist, "do_3d_projection"):
                # a 3-D collection is projected by its axes' draw, which blitting skips
                artist.do_3d_projection()
            artist.axes.draw_artist(artist)
        width, height = canvas.get_width_height()
        frame = Image.frombuffer(
            "RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1
        ).convert("RGB")
        if self._clock is not None:
            self._clock.draw(frame, self.clock_text)
        # one palette for the whole GIF, from the first frame (every moving artist is in it):
        # mapping a frame onto a fixed palette costs ~1 ms, GIF's adaptive quantization of each
        # RGB frame ~50 ms
        if self._palette is None:
            # one index short of 128, so that index 127 is free for the unchanged pixels
            self._palette = frame.quantize(colors=GIF_COLORS, method=Image.Quantize.MEDIANCUT)
        self._frames.append(frame.quantize(palette=self._palette, dither=Image.Dither.NONE))

    def finish(self) -> None:
        """Write the frames as a GIF: the first whole, each next one with the pixels that did
        not change since the frame before set to a transparent index (:data:`GIF_COLORS`; the
        frames are kept, not disposed), which Pillow crops to the changed box. Pillow's
        ``optimize`` does the same but also counts and remaps each frame's palette, a third of
        the GIF's time; every frame is on the one palette of the first."""
        frames = self._frames
        if len(frames) < 2 or self._palette is None:
            super().finish()
            return
        palette = self._palette.getpalette() or []
        previous = np.asarray(frames[0])
        deltas = []
        for frame in frames[1:]:
            current = np.asarray(frame)
            delta = Image.fromarray(np.where(current == previous, GIF_COLORS, current), mode="P")
            delta.putpalette(palette)
            deltas.append(delta)
            previous = current
        frames[0].save(
            self.outfile,
            save_all=True,
            append_images=deltas,
            duration=int(1000 / self.fps),
            loop=0,
            optimize=False,
            transparency=GIF_COLORS,
            disposal=1,
        )


@_one_collection()
def write_motion_gif(
    history: TimeHistory,
    model: GraspModel,
    out: str | Path,
    *,
    trajectory: Trajectory | None = None,
    max_frames: int = GIF_FRAMES,
    fps: int = GIF_FPS,
    dpi: int = 72,
    outline: FloatArray | None = None,
    label: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    path: tuple[FloatArray, FloatArray] | None = None,
) -> Path | None:
    """An animated GIF of the snapshots: at most ``max_frames`` states, evenly subsampled (first
    and last kept), drawn at ``dpi`` and written by Pillow (planar: blitted frames, in 3-D too:
    the view does not move, so the panes and ticks are drawn once and only the hand and the
    object frame are redrawn; one palette for every frame, and after the first frame only the
    pixels that changed, :meth:`_BlitPillowWriter.finish`).

    ``progress(done, total)`` is called after each frame."""
    if history.steps == 0:
        log.info("motion.gif: skipped, the history has no states")
        return None
    idx = _subsample(history.steps, max(2, int(max_frames)))
    wire = None if model.planar else object_wireframe(model)
    geos = [hand_geometry(model, history.states[k], outline=outline, wireframe=wire) for k in idx]
    t_path, p_path = object_path(history, model) if path is None else path
    out_file = Path(out)
    desired = None if trajectory is None else desired_path(trajectory, t_path)
    d = 2 if model.planar else 3
    extent = [np.vstack([g.points() for g in geos]), p_path[:, :d]]
    if desired is not None:
        extent.append(desired[:, :d])
    pts = np.vstack(extent)
    fig = _new_figure(6.0, 5.0, dpi)
    if model.planar:
        ax = fig.add_subplot()
        (xlim, ylim) = _limits(pts)
        if desired is not None:
            ax.plot(desired[:, 0], desired[:, 1], "--", color="0.55", lw=1, label="desired path")
        (trace,) = ax.plot([], [], "-", color="k", lw=1, label="object path")
        lines, tips, patch = _draw_planar(ax, geos[0])
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        _finish(ax, xlabel="x [m]", ylabel="y [m]", title=_title("motion", label))
        path_handles = [
            h for h in ax.get_lines() if h.get_label() in ("desired path", "object path")
        ]
        ax.legend(handles=path_handles, loc="lower left", fontsize="x-small")
        _layout(fig, bottom=0.5)
        moving: list[Any] = [trace, *lines, tips]
        if patch is not None:
            moving.insert(1, patch)
        writer = _BlitPillowWriter(fps=fps, artists=moving, clock=_FrameClock(ax))
        with writer.saving(fig, str(out_file), dpi):
            for j, (k, geo) in enumerate(zip(idx, geos, strict=True)):
                for line, pts_k in zip(lines, geo.links, strict=True):
                    line.set_data(pts_k[:, 0], pts_k[:, 1])
                tips.set_data(geo.tips[:, 0], geo.tips[:, 1])
                if patch is not None and geo.outline is not None:
                    patch.set_xy(geo.outline)
                upto = t_path <= history.time[k] + 1e-12
                trace.set_data(p_path[upto, 0], p_path[upto, 1])
                writer.clock_text = f"t = {history.time[k]:.2f} s"
                writer.grab_frame()
                if progress is not None:
                    progress(j + 1, idx.size)
    else:
        ax3: Any = fig.add_subplot(projection="3d")
        lims = _cube_limits(pts)
        scale = lims[0][1] - lims[0][0]
        if desired is not None:
            _line3d(ax3, desired, ls="--", color="0.55")
        artists = _draw_spatial(ax3, geos[0], scale)
        ax3.set_xlim(*lims[0])
        ax3.set_ylim(*lims[1])
        ax3.set_zlim(*lims[2])
        ax3.set_box_aspect((1, 1, 1))
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
        ax3.set_title(_title("motion", label))
        writer = _BlitPillowWriter(fps=fps, artists=artists.moving(), clock=_FrameClock(ax3))
        with writer.saving(fig, str(out_file), dpi):
            for j, (k, geo) in enumerate(zip(idx, geos, strict=True)):
                _update_spatial(artists, geo, scale)
                writer.clock_text = f"t = {history.time[k]:.2f} s"
                writer.grab_frame()
                if progress is not None:
                    progress(j + 1, idx.size)
    log.info("wrote %s (%d frames)", out_file, idx.size)
    return out_file


@_one_collection()
def plot_run(
    history: TimeHistory,
    model: GraspModel,
    out_dir: str | Path,
    *,
    trajectory: Trajectory | None = None,
    gain_laws: Mapping[str, GainLawSpec] | None = None,
    snapshot_times: Sequence[float] | None = None,
    gif: bool = True,
    max_gif_frames: int = GIF_FRAMES,
    object_outline: FloatArray | None = None,
    signal_figures: Sequence[SignalFigure] = (),
    label: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Write the figures of one run into ``out_dir`` (created) and return the paths written.

    See the module docstring for the files. ``trajectory`` gives the desired path (Fig. 3, 4),
    ``gain_laws`` maps a task name to ``(law, (v_min, v_max), label)`` (Fig. 5; see
    :func:`gain_laws_from_tasks`), ``snapshot_times`` the instants of Fig. 3 (default six evenly
    spread), ``object_outline`` the object's polygon in the object frame (planar; default
    :func:`object_outline`), ``signal_figures`` the figures of single signals a configuration
    declares (:class:`FigureSelection`), ``label`` is appended to the titles, ``progress(done,
    total)`` is called after each figure and GIF frame. Missing data skips a figure with a log
    message.
    """
    _check_history(history, model)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if history.failure:
        log.warning("plotting a run that failed: %s", history.failure)
    written: list[Path] = []
    path = object_path(history, model)
    builders: list[tuple[str, Callable[[], Figure | None]]] = [
        (
            "fig3_snapshots.png",
            lambda: figure_snapshots(
                history,
                model,
                times=snapshot_times,
                trajectory=trajectory,
                path=path,
                outline=object_outline,
                label=label,
            ),
        ),
        (
            "fig4_path.png",
            lambda: figure_path(history, model, trajectory=trajectory, path=path, label=label),
        ),
        ("fig5_gains.png", lambda: figure_gains(history, gain_laws, label=label)),
        ("fig6_pose_error.png", lambda: figure_pose_error(history, label=label)),
    ]
    builders += [
        (s.filename, lambda s=s: figure_signal(history, s, label=label))  # type: ignore[misc]
        for s in signal_figures
    ]
    builders += [
        ("fig9_contacts.png", lambda: figure_contacts(history, model, label=label)),
        ("fig_signals.png", lambda: figure_signals_grid(history, label=label)),
        ("fig_residuals.png", lambda: figure_residuals(history, label=label)),
    ]
    frames = min(max(2, int(max_gif_frames)), max(history.steps, 2)) if gif else 0
    total = len(builders) + frames
    for k, (name, build) in enumerate(builders):
        fig = build()
        if fig is not None:
            _save(fig, out / name, written)
        if progress is not None:
            progress(k + 1, total)
    if gif:
        gif_path = write_motion_gif(
            history,
            model,
            out / "motion.gif",
            trajectory=trajectory,
            max_frames=max_gif_frames,
            outline=object_outline,
            label=label,
            path=path,
            progress=None
            if progress is None
            else (lambda done, _n: progress(len(builders) + done, total)),
        )
        if gif_path is not None:
            written.append(gif_path)
    return written


# ---------------------------------------------------------------------------------------------
# Gain laws of a task stack
# ---------------------------------------------------------------------------------------------


def _law_range(law: GainLaw) -> tuple[float, float]:
    start = float(getattr(law, "start", 0.0))
    width = float(getattr(law, "width", 1.0))
    if isinstance(law, Saturating):
        return (start, start + 2.0 * width)
    if getattr(law, "direction", "above") == "below":
        return (start - 2.0 * width, start + 1.0 * width)
    return (start - 1.0 * width, start + 2.0 * width)


def gain_laws_from_tasks(tasks: Iterable[object]) -> dict[str, GainLawSpec]:
    """The ``gain_laws`` argument of :func:`plot_run` for the tasks with a variable gain law.

    Tasks whose ``gain`` is a :class:`~dexik.tasks.activation.GainLaw` other than a constant are
    kept; the variable range spans the law's transition with a margin (one ``width`` before the
    start, two after; ``[start, start + 2 width]`` for a saturating law), and the variable is
    named after the task (a joint name, ``d_ab`` for a contact distance, ``‖e‖`` for an error
    norm: :meth:`~dexik.tasks.task.FunctionTask.gain_variable_label`)."""
    out: dict[str, GainLawSpec] = {}
    for task in tasks:
        if not isinstance(task, FunctionTask) or isinstance(task.gain, Constant):
            continue
        law, name, vlabel = task.gain, task.name, task.gain_variable_label()
        out[name] = (law, _law_range(law), vlabel)
    return out


# ---------------------------------------------------------------------------------------------
# Comparison of runs
# ---------------------------------------------------------------------------------------------


def default_styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Line styles as in the paper: a run whose name says it has no secondary tasks (contains
    ``without``, ``primary``, ``no_secondary`` or ``nosec``) dashed, the others solid; an ``hqp``
    run, and any further run, in its own colour."""
    styles: dict[str, dict[str, Any]] = {}
    palette = iter(["C1", "C2", "C4", "C5", "C6", "C7", "C8", "C9"])
    for name in names:
        low = name.lower()
        if any(w in low for w in ("without", "primary", "no_secondary", "nosec")):
            styles[name] = {"color": "C0", "ls": "--", "lw": 1.8}
        else:
            styles[name] = {"color": "C2" if "hqp" in low else "", "ls": "-", "lw": 1.5}
    used = {s["color"] for s in styles.values() if s["color"]}
    for name in names:
        if not styles[name]["color"]:
            color = next(palette)
            while color in used:
                color = next(palette)
            styles[name]["color"] = color
            used.add(color)
    return styles


def _styles(names: Sequence[str], styles: Mapping[str, Mapping[str, Any]] | None) -> dict[str, Any]:
    out = default_styles(names)
    for name, style in (styles or {}).items():
        if name in out:
            out[name] = {**out[name], **dict(style)}
    return out


def _compare_series(
    histories: Mapping[str, TimeHistory],
    styles: Mapping[str, Mapping[str, Any]],
    key: str,
    source: str,
    *,
    title: str,
    ylabel: str,
    references: Sequence[tuple[float, str]] = (),
    difference: bool = False,
) -> Figure | None:
    runs = {
        name: getattr(h, source)[key] for name, h in histories.items() if key in getattr(h, source)
    }
    if not runs:
        log.info("comparison of %r: skipped, no run has it", key)
        return None
    missing = [name for name in histories if name not in runs]
    if missing:
        log.info("comparison of %r: runs %s do not have it", key, missing)
    ref_name = next(iter(runs))
    ref_t = histories[ref_name].time
    others = [
        n
        for n in runs
        if n != ref_name
        and histories[n].time.shape == ref_t.shape
        and np.allclose(histories[n].time, ref_t)
    ]
    two = difference and bool(others)
    fig = _new_figure(8, 6.2 if two else 4.2)
    ax = fig.add_subplot(2 if two else 1, 1, 1)
    for name, values in runs.items():
        ax.plot(histories[name].time, values, label=name, **styles[name])
    for k, (value, text) in enumerate(references):
        ax.axhline(value, color=("C3", "0.4", "C2")[k % 3], ls=":", lw=1.4, label=text)
    _finish(ax, xlabel="" if two else TIME_LABEL, ylabel=ylabel, title=title)
    _legend(ax, loc="best")
    if two:
        axd = fig.add_subplot(2, 1, 2, sharex=ax)
        for name in others:
            axd.plot(
                ref_t,
                runs[name] - runs[ref_name],
                label=f"{name} − {ref_name}",
                **styles[name],
            )
        axd.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
        _finish(axd, xlabel=TIME_LABEL, ylabel=f"difference to {ref_name!r}")
        _legend(axd, loc="best")
    _layout(fig)
    return fig


def _contact_series(
    history: TimeHistory, model: GraspModel | None
) -> list[tuple[str, FloatArray, bool]]:
    """``(label, values, varying)`` of every contact coordinate: from the model if given, else
    from the variables named ``xi_*``, ``u_*``, ``v_*``."""
    if model is not None and history.states.shape[1:] == (model.n_variables,):
        return [(c.label, c.values, c.varying) for c in contact_coordinates(history, model)]
    out = []
    for j, name in enumerate(history.variable_names):
        for prefix, sym in (("xi_", "ξ"), ("u_", "u"), ("v_", "v")):
            if name.startswith(prefix):
                out.append((f"{sym}_{name[len(prefix) :]}", history.states[:, j], True))
    return out


def _figure_compare_contacts(
    histories: Mapping[str, TimeHistory],
    styles: Mapping[str, Mapping[str, Any]],
    model: GraspModel | None,
) -> Figure | None:
    series = {name: _contact_series(h, model) for name, h in histories.items()}
    labels: list[str] = []
    for rows in series.values():
        for lab, _, varying in rows:
            if varying and lab not in labels:
                labels.append(lab)
    if not labels:
        log.info("comparison of contacts: skipped, no run has a sliding contact coordinate")
        return None
    constants: dict[str, float] = {}
    for rows in series.values():
        for lab, values, varying in rows:
            if not varying:
                constants.setdefault(lab, float(values[0]))
    fig = _new_figure(8, 2.9 * len(labels) + 0.6)
    first: Axes | None = None
    for j, lab in enumerate(labels):
        ax = fig.add_subplot(len(labels), 1, j + 1, sharex=first)
        first = first or ax
        for name, rows in series.items():
            for row_label, values, _ in rows:
                if row_label == lab:
                    ax.plot(histories[name].time, values, label=name, **styles[name])
        for clab, value in sorted(constants.items()):
            ax.axhline(value, color="0.55", ls="-.", lw=1.0)
            ax.annotate(
                f"{clab} (constant)",
                (0.995, value),
                xycoords=("axes fraction", "data"),
                ha="right",
                va="bottom",
                fontsize="x-small",
                color="0.35",
            )
        last = j == len(labels) - 1
        _finish(ax, xlabel=TIME_LABEL if last else "", ylabel=f"{lab} [m]", title=lab)
        _legend(ax, loc="best", ncol=2)
    fig.suptitle("Fig. 9 — contact coordinates, runs compared")
    _layout(fig)
    return fig


def _figure_compare_path(
    histories: Mapping[str, TimeHistory],
    styles: Mapping[str, Mapping[str, Any]],
    models: Mapping[str, GraspModel],
    trajectory: Trajectory | None,
) -> Figure | None:
    """Fig. 4 compared: every run whose model is known is drawn, planar runs in the plane and
    spatial runs in 3-D (two panels when both kinds are compared); a run that cannot be drawn
    (no model, or a history that does not match it) is named in the figure and in the log."""
    paths: dict[str, tuple[FloatArray, FloatArray]] = {}
    planar: dict[str, bool] = {}
    left_out: list[str] = []
    for name, h in histories.items():
        m = models.get(name)
        if m is None or h.states.shape[1:] != (m.n_variables,) or h.steps == 0:
            left_out.append(name)
            continue
        paths[name] = object_path(h, m)
        planar[name] = m.planar
    if not paths:
        log.info("comparison of paths: skipped, no run has a matching model (%s)", left_out)
        return None
    if left_out:
        log.warning("fig4_path_comparison.png: runs %s not drawn (no matching model)", left_out)
    kinds = [k for k in (True, False) if k in planar.values()]
    fig = _new_figure(7 * len(kinds), 6)
    for j, is_planar in enumerate(kinds):
        names = [n for n in paths if planar[n] == is_planar]
        title = "Fig. 4 — object path, runs compared" + (
            "" if len(kinds) == 1 else (" (planar runs)" if is_planar else " (spatial runs)")
        )
        if is_planar:
            ax = fig.add_subplot(1, len(kinds), j + 1)
            if trajectory is not None and trajectory.planar:
                t = paths[names[0]][0]
                desired = desired_path(trajectory, t)
                ax.plot(desired[:, 0], desired[:, 1], color="k", lw=3, alpha=0.25, label="desired")
            for name in names:
                p = paths[name][1]
                ax.plot(p[:, 0], p[:, 1], label=name, **styles[name])
            ax.set_aspect("equal", adjustable="datalim")
            _finish(ax, xlabel="x [m]", ylabel="y [m]", title=title)
            _legend(ax, loc="best")
        else:
            ax3: Any = fig.add_subplot(1, len(kinds), j + 1, projection="3d")
            if trajectory is not None and not trajectory.planar:
                t = paths[names[0]][0]
                desired = desired_path(trajectory, t)
                ax3.plot(desired[:, 0], desired[:, 1], desired[:, 2], color="k", lw=3, alpha=0.25)
            for name in names:
                p = paths[name][1]
                ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=name, **styles[name])
            ax3.set_xlabel("x [m]")
            ax3.set_ylabel("y [m]")
            ax3.set_zlabel("z [m]")
            ax3.set_title(title)
            ax3.legend(fontsize="small")
    if left_out:
        fig.text(
            0.01,
            0.01,
            f"not drawn (no matching model): {', '.join(left_out)}",
            fontsize="small",
            color="C3",
        )
    _layout(fig, bottom=0.8 if left_out else 0.6, three_d=not kinds[0])
    return fig


@_one_collection()
def plot_comparison(
    histories: Mapping[str, TimeHistory],
    out_dir: str | Path,
    *,
    styles: Mapping[str, Mapping[str, Any]] | None = None,
    model: GraspModel | None = None,
    trajectory: Trajectory | None = None,
    models: Mapping[str, GraspModel] | None = None,
    signal_figures: Sequence[SignalFigure] = (),
) -> list[Path]:
    """Overlay several runs (name -> history) as the paper does and return the paths written.

    Files: ``fig6_pose_error_comparison.png`` (with the difference of every run to the first
    one, which the paper's claim says is integration error only), ``<file>_comparison.png`` for
    every figure of ``signal_figures`` (:class:`FigureSelection`; the case study's q3 and d13,
    Figs. 7 and 8), ``fig9_contacts_comparison.png`` and, when ``model`` is given,
    ``fig4_path_comparison.png`` (the object pose needs the model: ``models`` maps a run to its
    own, ``model`` is used for the others; planar and spatial runs get a panel each, and a run
    without a matching model is named in the figure; ``trajectory`` adds the desired path). ``styles`` overrides :func:`default_styles` per run (matplotlib line
    keywords). A figure whose data no run has is skipped with a log message."""
    if not histories:
        log.info("plot_comparison: no runs given, nothing written")
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = _styles(list(histories), styles)
    written: list[Path] = []
    figures: list[tuple[str, Figure | None]] = [
        (
            "fig6_pose_error_comparison.png",
            _compare_series(
                histories,
                st,
                "pose_error",
                "residuals",
                title="Fig. 6 — object pose error, runs compared",
                ylabel="mean over fingers of ‖e_i‖ [m, rad]",
                difference=True,
            ),
        )
    ]
    for spec in signal_figures:
        figures.append(
            (
                _comparison_name(spec.filename),
                _compare_series(
                    histories,
                    st,
                    spec.signal,
                    "signals",
                    title=spec.title + ", runs compared",
                    ylabel=spec.ylabel,
                    references=spec.references,
                ),
            )
        )
    figures.append(("fig9_contacts_comparison.png", _figure_compare_contacts(histories, st, model)))
    by_run = {n: m for n in histories if (m := (models or {}).get(n, model)) is not None}
    if by_run:
        figures.append(
            ("fig4_path_comparison.png", _figure_compare_path(histories, st, by_run, trajectory))
        )
    else:
        log.info("fig4_path_comparison.png: skipped, the object path needs the model")
    for name, fig in figures:
        if fig is not None:
            _save(fig, out / name, written)
    return written
