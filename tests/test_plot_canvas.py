"""The figures' Agg canvas (dexik.plot_canvas): cached strings draw the pixels matplotlib draws
(exactly where a string's origin is a whole pixel, shifted by under a pixel elsewhere), in one
figure and across figures; the PNG writer writes the canvas's pixels."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import IdentityTransform
from PIL import Image

from dexik import plot_canvas
from dexik.exceptions import DexikError


def _draw(fig: Figure) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()  # type: ignore[attr-defined]


def _figure(canvas: type[FigureCanvasAgg], title: str) -> Figure:
    fig = Figure(figsize=(5, 3.5), dpi=110)
    canvas(fig)
    ax = fig.add_subplot()
    ax.plot([0.0, 10.0, 20.0], [1.0, 3.0, 2.0], label="q₃ — joint 3")
    ax.set_title(title)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("‖e_i‖ · 10⁻¹⁶")  # rotated, non-ASCII
    ax.text(5.0, 2.5, r"$\alpha_{3}$ mathtext", fontsize="small")  # never cached
    ax.text(2.0, 1.5, "bold, tilted", fontweight="bold", rotation=30)
    # the same strings in another size and weight: cached apart
    ax.text(12.0, 1.2, "time t [s]", fontsize=15)
    ax.text(12.0, 2.6, title, fontweight="bold", fontsize="small")
    ax.legend(fontsize="x-small")
    return fig


def _pixel_texts(canvas: type[FigureCanvasAgg]) -> Figure:
    """Strings whose origins fall on whole pixels (pixel coordinates, left/baseline aligned):
    the same strings in two sizes and weights, and strings that share glyphs."""
    fig = Figure(figsize=(4, 2), dpi=100)
    canvas(fig)
    ident = IdentityTransform()
    for k, (text, kw) in enumerate(
        [
            ("time t [s]", {}),
            ("time t [s]", {"fontsize": 15}),
            ("time t [s]", {"fontweight": "bold"}),
            ("t = 1.00 s", {"fontsize": "small"}),
            ("10⁻¹⁶ ‖e‖ — q₃", {}),
        ]
    ):
        fig.text(10, 10 + 36 * k, text, transform=ident, ha="left", va="baseline", **kw)
    return fig


def test_cached_text_at_whole_pixels_draws_the_pixels_matplotlib_draws() -> None:
    plot_canvas.clear_cache()
    plain = _draw(_pixel_texts(FigureCanvasAgg))
    first = _draw(_pixel_texts(plot_canvas.CachingCanvasAgg))  # fills the cache
    cached = plot_canvas.cache_sizes()
    second = _draw(_pixel_texts(plot_canvas.CachingCanvasAgg))  # drawn from it
    assert np.mean(plain[..., :3] < 128) > 0.01  # there is text
    np.testing.assert_array_equal(first, plain)
    np.testing.assert_array_equal(second, plain)
    if plot_canvas.TEXT_CACHE_SUPPORTED:
        assert cached[0] == 5  # one entry per (string, font, size)
        assert plot_canvas.cache_sizes() == cached  # the second figure added nothing


def test_cached_text_moves_strings_by_under_a_pixel_and_nothing_else() -> None:
    """Elsewhere a string's origin is rounded to a whole pixel: only pixels next to text change
    (the lines, ticks, frame and legend box are matplotlib's), and by a sub-pixel shift."""
    plot_canvas.clear_cache()
    fig = _figure(plot_canvas.CachingCanvasAgg, "t = 1.00 s")
    cached = _draw(fig).astype(int)
    plain = _draw(_figure(FigureCanvasAgg, "t = 1.00 s")).astype(int)
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    near_text = np.zeros(cached.shape[:2], dtype=bool)
    height = cached.shape[0]
    for text in fig.findobj(Text):
        if not text.get_visible() or not text.get_text():
            continue
        box = text.get_window_extent(renderer)
        x0, x1 = int(np.floor(box.x0)) - 2, int(np.ceil(box.x1)) + 2
        y0, y1 = height - int(np.ceil(box.y1)) - 2, height - int(np.floor(box.y0)) + 2
        near_text[max(y0, 0) : y1, max(x0, 0) : x1] = True
    differ = np.any(cached != plain, axis=2)
    if not plot_canvas.TEXT_CACHE_SUPPORTED:
        assert not differ.any()
        return
    assert differ.any() and not (differ & ~near_text).any()
    assert differ.mean() < 0.03
    # the ink of the text is the same amount, shifted: its total darkness within 3 %
    ink_cached = (255 - cached[..., :3])[near_text].sum()
    ink_plain = (255 - plain[..., :3])[near_text].sum()
    assert ink_cached == pytest.approx(ink_plain, rel=0.03)


def test_a_new_size_or_dpi_gets_a_new_renderer() -> None:
    fig = plot_canvas.new_figure(4.0, 3.0, 100)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    assert isinstance(renderer, plot_canvas.TextCachingRenderer)
    assert (renderer.width, renderer.height) == (400, 300)
    assert fig.canvas.get_renderer() is renderer  # type: ignore[attr-defined]
    fig.set_dpi(50)
    smaller = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    assert smaller is not renderer and (smaller.width, smaller.height) == (200, 150)


def test_the_cache_is_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    if not plot_canvas.TEXT_CACHE_SUPPORTED:
        pytest.skip("this matplotlib has no layout the cache can keep")
    plot_canvas.clear_cache()
    monkeypatch.setattr(plot_canvas, "MAX_ENTRIES", 5)
    _draw(_figure(plot_canvas.CachingCanvasAgg, "bounded"))
    assert all(0 < n <= 5 for n in plot_canvas.cache_sizes())


def test_write_png_reads_back_as_the_canvas(tmp_path: Path) -> None:
    fig = _figure(plot_canvas.CachingCanvasAgg, "png")
    rgba = _draw(fig)
    plot_canvas.write_png(tmp_path / "f.png", rgba, 110)
    with Image.open(tmp_path / "f.png") as im:
        assert im.format == "PNG" and im.mode == "RGBA" and im.size == fig.canvas.get_width_height()
        assert im.info["dpi"] == pytest.approx((110, 110), abs=0.01)
        np.testing.assert_array_equal(np.asarray(im), rgba)
    np.testing.assert_array_equal(mpimg.imread(tmp_path / "f.png") * 255, rgba)
    with pytest.raises(DexikError, match=r"g\.png.*expected an \(h, w, 4\) uint8 RGBA image"):
        plot_canvas.write_png(tmp_path / "g.png", rgba[..., :3], 110)


def test_a_cache_that_draws_other_pixels_is_turned_off(monkeypatch: pytest.MonkeyPatch) -> None:
    """The probe compares the cached path with matplotlib's own drawing; a difference (here: a
    string origin moved by a pixel, as a changed private renderer part could) turns the cache
    off, and the figures are then matplotlib's pixels."""
    assert plot_canvas.cache_active() == plot_canvas.TEXT_CACHE_SUPPORTED
    monkeypatch.setattr(plot_canvas, "_checked", [])
    real = plot_canvas.TextCachingRenderer.draw_text

    def shifted(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):  # type: ignore[no-untyped-def]
        real(self, gc, x + 1.0, y, s, prop, angle, ismath=ismath, mtext=mtext)

    monkeypatch.setattr(plot_canvas.TextCachingRenderer, "draw_text", shifted)
    assert not plot_canvas.cache_active()
    monkeypatch.setattr(plot_canvas.TextCachingRenderer, "draw_text", real)
    plain = _draw(_figure(FigureCanvasAgg, "off"))
    np.testing.assert_array_equal(_draw(_figure(plot_canvas.CachingCanvasAgg, "off")), plain)
    assert plot_canvas.cache_sizes() == (0, 0)
