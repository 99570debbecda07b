"""The figures' Agg canvas (dexik.plot_canvas): cached text layouts draw the pixels matplotlib
draws, in one figure and across figures."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from dexik import plot_canvas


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


def test_cached_text_draws_the_pixels_matplotlib_draws() -> None:
    plot_canvas.clear_cache()
    plain = _draw(_figure(FigureCanvasAgg, "t = 1.00 s"))
    first = _draw(_figure(plot_canvas.CachingCanvasAgg, "t = 1.00 s"))  # fills the cache
    layouts, metrics = plot_canvas.cache_sizes()
    second = _draw(_figure(plot_canvas.CachingCanvasAgg, "t = 1.00 s"))  # drawn from it
    np.testing.assert_array_equal(first, plain)
    np.testing.assert_array_equal(second, plain)
    if plot_canvas.TEXT_CACHE_SUPPORTED:
        assert layouts > 10 and metrics > 10
        # the second figure drew the same strings: nothing new was laid out
        assert plot_canvas.cache_sizes() == (layouts, metrics)
    # a string seen for the first time is laid out, not taken for another one
    other = _draw(_figure(plot_canvas.CachingCanvasAgg, "t = 7.25 s"))
    np.testing.assert_array_equal(other, _draw(_figure(FigureCanvasAgg, "t = 7.25 s")))
    assert not np.array_equal(other, plain)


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
        assert im.format == "PNG" and im.mode == "RGB" and im.size == fig.canvas.get_width_height()
        assert im.info["dpi"] == pytest.approx((110, 110), abs=0.01)
        np.testing.assert_array_equal(np.asarray(im), rgba[..., :3])
    np.testing.assert_array_equal(mpimg.imread(tmp_path / "f.png")[..., :3] * 255, rgba[..., :3])
    with pytest.raises(ValueError, match="expected an"):
        plot_canvas.write_png(tmp_path / "g.png", rgba[..., :3], 110)
