"""Figures of a run and of a comparison (dexik.plots): files, contents and geometry.

The geometry drawn is checked against the numbers of docs/case_study.md (joint check points, tips,
the bar's corners at the initial object pose) and against the full grasp evaluation; the files
are read back (PNG with matplotlib, GIF with Pillow). Runs are short (2 s at dt = 0.02).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from PIL import Image

from case_study import (
    bar_clik_levels,
    bar_figure_selection,
    bar_grasp,
    bar_initial_state,
    bar_signals,
    bar_trajectory,
)
from dexik import plots
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.surface import PlanarCircle, PlanarLine, Sphere
from dexik.simulate import Controller, TimeHistory, simulate
from dexik.solvers.nullspace import ClikSolver
from kin_helpers import random_grasp

RUN_FILES = {
    "fig3_snapshots.png",
    "fig4_path.png",
    "fig5_gains.png",
    "fig6_pose_error.png",
    "fig7_q3.png",
    "fig8_d13.png",
    "fig9_contacts.png",
    "fig_signals.png",
    "fig_residuals.png",
    "motion.gif",
}
COMPARISON_FILES = {
    "fig4_path_comparison.png",
    "fig6_pose_error_comparison.png",
    "fig7_q3_comparison.png",
    "fig8_d13_comparison.png",
    "fig9_contacts_comparison.png",
}


def _run(model: GraspModel, secondary: bool) -> TimeHistory:
    controller = Controller(model, bar_clik_levels(secondary=secondary), ClikSolver("pinv"))
    return simulate(
        controller, bar_initial_state(model), duration=2.0, dt=0.02, signals=bar_signals()
    )


@pytest.fixture(scope="module")
def model() -> GraspModel:
    return bar_grasp()


@pytest.fixture(scope="module")
def runs(model: GraspModel) -> dict[str, TimeHistory]:
    return {"without": _run(model, False), "with": _run(model, True)}


def _check_png(path: Path) -> None:
    assert path.stat().st_size > 5_000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert 300 <= h <= 3000 and 400 <= w <= 3000, (path.name, img.shape)
    assert float(np.std(img[..., :3])) > 0.01, f"{path.name} is blank"


def _check_gif(path: Path, *, max_frames: int = 150) -> int:
    with Image.open(path) as im:
        frames = int(getattr(im, "n_frames", 1))
        assert im.format == "GIF"
        assert 1 < frames <= max_frames
        assert min(im.size) >= 100
    return frames


# -- geometry ----------------------------------------------------------------------------------


def test_snapshot_geometry_matches_case_study_numbers(model: GraspModel) -> None:
    geo = plots.hand_geometry(model, bar_initial_state(model))
    finger1 = [(-1.8, 2.2), (-1.0842, 1.5017), (-1.6683, 0.6901), (-0.9, 0.05)]
    finger4 = [(1.8, 2.2), (1.7708, 1.2004), (1.4108, 0.2675), (0.7158, -0.4516), (-0.2, -0.05)]
    assert geo.link_names[0].startswith("finger 1")
    np.testing.assert_allclose(geo.links[0], finger1, atol=1e-4)
    np.testing.assert_allclose(geo.links[3], finger4, atol=1e-4)
    tips = [(-0.9, 0.05), (-1.4, -0.05), (-0.2, 0.05), (-0.2, -0.05)]
    np.testing.assert_allclose(geo.tips, tips, atol=1e-9)
    np.testing.assert_allclose(geo.object_origin, (-0.8, 0.0), atol=1e-9)
    # the bar, 1.6 x 0.1, centred on the object pose P1 = (-0.8, 0, 0)
    assert geo.outline is not None
    corners = {(round(float(x), 6), round(float(y), 6)) for x, y in geo.outline}
    assert corners == {(-1.6, -0.05), (0.0, -0.05), (0.0, 0.05), (-1.6, 0.05)}


def test_outline_follows_the_object_rotation(model: GraspModel) -> None:
    x = bar_initial_state(model)
    geo = plots.hand_geometry(model, x)
    # an explicit outline is placed with R_o, o_o of finger 1: a point on the x axis of the object
    probe = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    placed = plots.hand_geometry(model, x, outline=probe).outline
    assert placed is not None
    R = geo.object_rotation
    np.testing.assert_allclose(placed, probe @ R.T + geo.object_origin, atol=1e-12)


def test_figure_selection_reads_the_configuration() -> None:
    """The case study's signal figures and bar outline come from its configuration data."""
    selection = bar_figure_selection()
    assert [f.filename for f in selection.signal_figures] == ["fig7_q3.png", "fig8_d13.png"]
    assert selection.signal_figures[0].references == ((math.pi / 2, "limit π/2"),)
    assert selection.comparison_files == ("fig7_q3_comparison.png", "fig8_d13_comparison.png")
    assert selection.outline is not None  # system.object.shape: bar 1.6 x 0.1
    np.testing.assert_allclose(np.ptp(selection.outline, axis=0), [1.6, 0.1])
    empty = plots.FigureSelection.from_resolved({"outputs": {"figures": True}})
    assert empty.signal_figures == () and empty.outline is None
    assert plots.FigureSelection.from_resolved(None) == plots.FigureSelection()


def test_unbounded_surfaces_draw_no_invented_outline() -> None:
    line = PlanarLine((0.0, 0.1))
    model, _ = random_grasp(
        np.random.default_rng(5), planar=True, surface=line, kinds=["point", "hard"]
    )
    assert plots.object_outline(model) is None


def test_outline_of_a_circle_is_the_circle() -> None:
    circle = PlanarCircle(0.3, (0.05, -0.02))
    model, _ = random_grasp(
        np.random.default_rng(3), planar=True, surface=circle, kinds=["point", "hard"]
    )
    outline = plots.object_outline(model)
    assert outline is not None
    radii = np.linalg.norm(outline - circle.center, axis=1)
    assert outline.shape[0] >= 32
    np.testing.assert_allclose(radii, 0.3, atol=1e-12)


def test_object_path_equals_the_full_grasp_evaluation(
    runs: dict[str, TimeHistory], model: GraspModel
) -> None:
    h = runs["with"]
    t, path = plots.object_path(h, model)
    np.testing.assert_allclose(t, h.time)
    np.testing.assert_allclose(path[0], (-0.8, 0.0, 0.0), atol=1e-9)
    for k in (0, 37, h.steps - 1):
        cs = model.evaluate(h.states[k]).contacts[0]
        np.testing.assert_allclose(path[k, :2], cs.o_o, atol=1e-12)
        assert path[k, 2] == pytest.approx(cs.object_angle, abs=1e-12)
    # subsampling keeps the first and the last state
    ts, sub = plots.object_path(h, model, max_points=10)
    assert ts.size == 10 and ts[0] == h.time[0] and ts[-1] == h.time[-1]
    np.testing.assert_allclose(sub[-1], path[-1])


def test_contact_coordinates(runs: dict[str, TimeHistory], model: GraspModel) -> None:
    h = runs["with"]
    coords = {c.label: c for c in plots.contact_coordinates(h, model)}
    assert set(coords) == {"ξ_1", "ξ_2", "ξ_3", "ξ_4"}
    assert coords["ξ_1"].varying and coords["ξ_3"].varying
    np.testing.assert_array_equal(coords["ξ_1"].values, h.states[:, model.index("xi_1")])
    np.testing.assert_array_equal(coords["ξ_3"].values, h.states[:, model.index("xi_3")])
    assert not coords["ξ_2"].varying and np.all(coords["ξ_2"].values == -0.6)
    assert not coords["ξ_4"].varying and np.all(coords["ξ_4"].values == 0.6)
    assert coords["ξ_1"].bounds == (-0.8, 0.8) and coords["ξ_1"].unit == "m"


# -- figure contents ---------------------------------------------------------------------------


def _lines(fig: object) -> list:
    return [line for ax in fig.axes for line in ax.get_lines()]  # type: ignore[attr-defined]


def test_q3_and_d13_figures_draw_the_signal_and_the_limits(runs: dict[str, TimeHistory]) -> None:
    h = runs["with"]
    q3, d13 = bar_figure_selection().signal_figures
    fig = plots.figure_signal(h, q3)
    assert fig is not None
    lines = _lines(fig)
    assert any(np.array_equal(line.get_ydata(), h.signals["q3"]) for line in lines)
    assert any(np.allclose(line.get_ydata(), math.pi / 2) for line in lines)
    fig = plots.figure_signal(h, d13)
    assert fig is not None
    assert any(np.allclose(line.get_ydata(), 0.3) for line in _lines(fig))


def test_contact_figure_draws_constants_flat(
    runs: dict[str, TimeHistory], model: GraspModel
) -> None:
    h = runs["with"]
    lines = {line.get_label(): line for line in _lines(plots.figure_contacts(h, model))}
    np.testing.assert_array_equal(lines["ξ_1"].get_ydata(), h.states[:, model.index("xi_1")])
    assert lines["ξ_2 (constant)"].get_linestyle() == "--"
    assert np.all(np.asarray(lines["ξ_2 (constant)"].get_ydata()) == -0.6)
    assert np.all(np.asarray(lines["ξ_4 (constant)"].get_ydata()) == 0.6)


def test_gain_laws_from_the_case_study_tasks(runs: dict[str, TimeHistory]) -> None:
    tasks = [t for level in bar_clik_levels(secondary=True) for t in level]
    laws = plots.gain_laws_from_tasks(tasks)
    assert set(laws) == {"a_joint_limit", "b_collision", "c_centering"}
    law, (lo, hi), label = laws["a_joint_limit"]
    q_on = math.pi / 2 - 0.10
    assert lo < q_on < q_on + 0.08 < hi and "qA3" in label
    assert law(lo) == 0.0 and law(hi) == pytest.approx(10.0)
    law, (lo, hi), _ = laws["b_collision"]
    assert lo < 0.30 < 0.40 < hi and law(lo) == pytest.approx(20.0) and law(hi) == 0.0
    law, (lo, hi), _ = laws["c_centering"]
    assert law(lo) == 0.0 and law(hi) == pytest.approx(10.0)
    fig = plots.figure_gains(runs["with"], laws)
    assert fig is not None
    lines = {line.get_label(): line for line in _lines(fig)}
    # the recorded gain of task a over time, and the law drawn over its range
    np.testing.assert_array_equal(
        lines["a_joint_limit"].get_ydata(), runs["with"].gains["gain.a_joint_limit"]
    )
    curve = lines["10 * S((v - 1.4708)/0.08)"]
    v, k = np.asarray(curve.get_xdata()), np.asarray(curve.get_ydata())
    expected = 10 * (1 - np.cos(np.pi * np.clip((v - q_on) / 0.08, 0, 1))) / 2
    np.testing.assert_allclose(k, expected, atol=1e-12)


def test_default_styles_follow_the_paper() -> None:
    st = plots.default_styles(["without", "with", "hqp"])
    assert st["without"]["ls"] == "--"
    assert st["with"]["ls"] == "-" and st["hqp"]["ls"] == "-"
    assert len({s["color"] for s in st.values()}) == 3


# -- files -------------------------------------------------------------------------------------


def test_plot_run_writes_every_figure(
    runs: dict[str, TimeHistory], model: GraspModel, tmp_path: Path
) -> None:
    tasks = [t for level in bar_clik_levels(secondary=True) for t in level]
    seen: list[tuple[int, int]] = []
    written = plots.plot_run(
        runs["with"],
        model,
        tmp_path / "run",
        trajectory=bar_trajectory(),
        gain_laws=plots.gain_laws_from_tasks(tasks),
        snapshot_times=[0.0, 1.0, 2.0],
        max_gif_frames=20,
        signal_figures=bar_figure_selection().signal_figures,
        label="with secondary tasks",
        progress=lambda done, total: seen.append((done, total)),
    )
    assert {p.name for p in written} == RUN_FILES
    assert all(p.parent == tmp_path / "run" and p.exists() for p in written)
    # progress while they render: after each figure and each GIF frame, up to the total
    assert len(seen) == len(RUN_FILES) - 1 + 20
    assert [d for d, _ in seen] == list(range(1, len(seen) + 1))
    assert {n for _, n in seen} == {len(seen)}
    for p in written:
        if p.suffix == ".png":
            _check_png(p)
    assert _check_gif(tmp_path / "run" / "motion.gif") == 20


def test_missing_signals_are_skipped(
    runs: dict[str, TimeHistory],
    model: GraspModel,
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    bare = dataclasses.replace(runs["without"], signals={}, residuals={}, gains={})
    with caplog.at_level(logging.INFO, logger="dexik.plots"):
        written = plots.plot_run(
            bare, model, tmp_path, gif=False, signal_figures=bar_figure_selection().signal_figures
        )
    assert {p.name for p in written} == {"fig3_snapshots.png", "fig4_path.png", "fig9_contacts.png"}
    text = caplog.text
    for what in ("fig5", "fig6", "fig7_q3.png", "fig8_d13.png", "fig_signals", "fig_residuals"):
        assert f"{what}: skipped" in text, what
    for p in written:
        _check_png(p)


def test_plot_comparison_writes_every_overlay(
    runs: dict[str, TimeHistory],
    model: GraspModel,
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    three = {**runs, "hqp": runs["with"]}
    figures = bar_figure_selection().signal_figures
    written = plots.plot_comparison(
        three, tmp_path / "cmp", model=model, trajectory=bar_trajectory(), signal_figures=figures
    )
    assert {p.name for p in written} == COMPARISON_FILES
    for p in written:
        _check_png(p)
    # without a model the object path cannot be computed: skipped, the rest still written
    with caplog.at_level(logging.INFO, logger="dexik.plots"):
        written = plots.plot_comparison(
            runs, tmp_path / "nomodel", styles={"with": {"lw": 3}}, signal_figures=figures
        )
    assert {p.name for p in written} == COMPARISON_FILES - {"fig4_path_comparison.png"}
    assert "needs the model" in caplog.text
    bare = {k: dataclasses.replace(h, signals={}, residuals={}) for k, h in runs.items()}
    written = plots.plot_comparison(bare, tmp_path / "bare", signal_figures=figures)
    assert {p.name for p in written} == {"fig9_contacts_comparison.png"}  # from xi_* variables


def test_spatial_model_run(tmp_path: Path) -> None:
    model, x0 = random_grasp(
        np.random.default_rng(7),
        planar=False,
        surface=Sphere(0.4, (0.1, 0.0, -0.1)),
        kinds=["point", "hard"],
    )
    t = np.linspace(0.0, 1.0, 12)
    wiggle = 0.05 * np.sin(2 * np.pi * t)[:, None] * np.ones(model.n_variables)
    states = x0 + wiggle
    nan = np.full(t.size, np.nan)
    history = TimeHistory(
        variable_names=list(model.variable_names),
        time=t,
        states=states,
        signals={"s": states[:, 0]},
        residuals={},
        gains={},
        statuses=["ok"] * t.size,
        step_times=nan,
        build_times=nan,
        solve_times=nan,
    )
    written = plots.plot_run(history, model, tmp_path, max_gif_frames=4)
    names = {p.name for p in written}
    assert names == {
        "fig3_snapshots.png",
        "fig4_path.png",
        "fig9_contacts.png",
        "fig_signals.png",
        "motion.gif",
    }
    geo = plots.hand_geometry(model, x0)
    assert geo.outline is None and geo.tips.shape == (2, 3)
    np.testing.assert_allclose(geo.object_origin, model.evaluate(x0).contacts[0].o_o, atol=1e-12)
    # the ball is drawn at the object pose: every wire point is 0.4 from the placed centre
    assert geo.wireframe
    R, o = geo.object_rotation, geo.object_origin
    centre = R @ np.array([0.1, 0.0, -0.1]) + o
    for line in geo.wireframe:
        np.testing.assert_allclose(np.linalg.norm(line - centre, axis=1), 0.4, atol=1e-12)
    coords = plots.contact_coordinates(history, model)
    assert [c.label for c in coords] == ["u_c0", "v_c0", "u_c1", "v_c1"]
    assert [c.varying for c in coords] == [True, True, False, False]
    for p in written:
        if p.suffix == ".png":
            _check_png(p)
    assert _check_gif(tmp_path / "motion.gif") == 4


def test_surface_wireframe_of_bounded_and_unbounded_charts() -> None:
    from dexik.kinematics.surface import Plane

    bounded = Plane(bounds=((-1.0, -2.0), (1.0, 2.0)))
    lines = plots.surface_wireframe(bounded, lines=4, samples=5)
    assert len(lines) == 8
    pts = np.vstack(lines)
    assert np.allclose(pts[:, 2], 0.0)
    assert pts[:, 0].min() == pytest.approx(-1.0) and pts[:, 1].max() == pytest.approx(2.0)
    assert plots.surface_wireframe(Plane()) == []  # unbounded: nothing to draw


def test_spatial_snapshot_artists_follow_the_geometry() -> None:
    """The 3-D snapshot's collections (the object frame's axes, the wireframe) are moved to a
    new state, and a blitted GIF frame draws them: a frame with the collections differs from one
    drawn without them, and frames of two object poses differ."""
    model, x0 = random_grasp(
        np.random.default_rng(7),
        planar=False,
        surface=Sphere(0.4, (0.1, 0.0, -0.1)),
        kinds=["point", "hard"],
    )
    wire = plots.object_wireframe(model)
    assert len(wire) == len(plots.surface_wireframe(model.contacts[0].surface))  # one surface
    x1 = x0 + 0.2
    geo0, geo1 = plots.hand_geometry(model, x0), plots.hand_geometry(model, x1, wireframe=wire)
    for a, b in zip(plots.hand_geometry(model, x1).wireframe, geo1.wireframe, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-15)
    fig = plots._new_figure(4.0, 4.0, 72)
    ax = fig.add_subplot(projection="3d")
    lims = plots._cube_limits(np.vstack([geo0.points(), geo1.points()]))
    ax.set_xlim(*lims[0])
    ax.set_ylim(*lims[1])
    ax.set_zlim(*lims[2])
    artists = plots._draw_spatial(ax, geo0, 1.0)
    plots._update_spatial(artists, geo1, 1.0)
    assert artists.wire is not None
    np.testing.assert_allclose(np.vstack(artists.wire._segments3d), np.vstack(geo1.wireframe))
    frame = np.asarray(artists.frame._segments3d)
    np.testing.assert_allclose(frame[:, 0], np.tile(geo1.object_origin, (3, 1)))
    np.testing.assert_allclose(frame[:, 1] - frame[:, 0], 0.15 * geo1.object_rotation.T)

    def frames(moving: list[object], geos: list[plots.HandGeometry]) -> list[np.ndarray]:
        writer = plots._BlitPillowWriter(fps=4, artists=moving)
        writer.setup(fig, "unused.gif", 72)
        for geo in geos:
            plots._update_spatial(artists, geo, 1.0)
            writer.grab_frame()
        return [np.asarray(f.convert("RGB")) for f in writer._frames]

    with_all = frames(artists.moving(), [geo0, geo1])
    without = frames(
        [a for a in artists.moving() if a not in (artists.frame, artists.wire)], [geo0]
    )
    assert not np.array_equal(with_all[0], without[0])  # the collections are drawn
    assert not np.array_equal(with_all[0], with_all[1])  # and moved


@pytest.mark.parametrize("colours", [5, 256])
def test_gif_frames_read_back_as_drawn(tmp_path: Path, colours: int) -> None:
    """The GIF stores the first frame whole and then only what changed (unchanged pixels
    transparent, frames kept): read back, every frame is the frame drawn, including a frame
    that repeats the one before and one that changes a single pixel; with a full palette and
    with one of 5 colours (the transparent index beyond it)."""
    rng = np.random.default_rng(3)
    if colours == 256:
        base = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    else:
        base = rng.integers(0, 256, (colours, 3), dtype=np.uint8)[
            rng.integers(0, colours, (60, 80))
        ]
    images = [base.copy()]
    for k in range(5):
        image = images[-1].copy()
        if k == 1:
            pass  # a frame equal to the one before
        elif k == 2:
            image[10, 20] = 255 - image[10, 20]
        else:
            image[5 * k : 5 * k + 20, 8 * k : 8 * k + 30] = image[0, k]
        images.append(image)
    writer = plots._BlitPillowWriter(fps=4, artists=[])
    writer._frames = []
    for image in images:
        frame = Image.fromarray(image, mode="RGB")
        if writer._palette is None:
            writer._palette = frame.quantize(colors=plots.GIF_COLORS)
        writer._frames.append(frame.quantize(palette=writer._palette, dither=Image.Dither.NONE))
    writer.outfile = str(tmp_path / "m.gif")
    writer.fps = 4
    writer.finish()
    drawn = [np.asarray(f.convert("RGB")) for f in writer._frames]
    with Image.open(tmp_path / "m.gif") as gif:
        assert gif.n_frames == len(images)
        for k in range(gif.n_frames):
            gif.seek(k)
            np.testing.assert_array_equal(np.asarray(gif.convert("RGB")), drawn[k], err_msg=str(k))
