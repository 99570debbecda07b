"""The Agg canvas the figures are drawn on: matplotlib's, with the layout of every text string
kept from one draw to the next, across figures.

matplotlib lays a string out (shapes it into glyphs with libraqm, ``FT2Font._layout``) and
measures it (``FT2Font.set_text``) again in every figure that draws it: about 0.5 ms a string,
a tenth of a run's figures, for the same few hundred tick labels ("0", "10", ..., "t = 0.00 s")
in figure after figure. :class:`TextCachingRenderer` keeps both per ``(string, font, size, dpi,
hinting, features, language)`` and draws the cached glyphs through the renderer's own glyph
path, so the pixels are those matplotlib draws (``tests/test_plot_canvas.py`` compares them).

The cache uses private parts of matplotlib's Agg renderer (``_prepare_font``,
``_draw_text_glyphs_and_boxes``, ``FT2Font._layout``, matplotlib >= 3.11); with a matplotlib
that lacks them (:data:`TEXT_CACHE_SUPPORTED` False) every call goes to matplotlib unchanged.
Mathtext and TeX strings are never cached.
"""

from __future__ import annotations

from typing import Any

from matplotlib.backends import backend_agg
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure

__all__ = ["TEXT_CACHE_SUPPORTED", "CachingCanvasAgg", "TextCachingRenderer", "new_figure"]

#: whether this matplotlib has the renderer internals the text cache draws through
TEXT_CACHE_SUPPORTED: bool = all(
    hasattr(RendererAgg, name) for name in ("_prepare_font", "_draw_text_glyphs_and_boxes")
) and hasattr(backend_agg, "get_hinting_flag")

#: entries kept per cache before it is emptied (a run's figures use a few hundred strings)
MAX_ENTRIES = 8192

_Glyphs = tuple[tuple[Any, int, float, float], ...]
_layouts: dict[tuple[Any, ...], _Glyphs] = {}
_metrics: dict[tuple[Any, ...], tuple[float, float, float]] = {}


def cache_sizes() -> tuple[int, int]:
    """``(layouts, metrics)``: how many strings the two caches hold."""
    return len(_layouts), len(_metrics)


def clear_cache() -> None:
    """Empty both caches."""
    _layouts.clear()
    _metrics.clear()


class TextCachingRenderer(RendererAgg):
    """matplotlib's Agg renderer with the layout and the extent of plain text strings cached
    (see the module docstring); everything else is matplotlib's."""

    def draw_text(
        self,
        gc: Any,
        x: float,
        y: float,
        s: str,
        prop: Any,
        angle: float,
        ismath: Any = False,
        mtext: Any = None,
    ) -> None:
        if ismath or not TEXT_CACHE_SUPPORTED:
            super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
            return
        font = self._prepare_font(prop)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        flags = backend_agg.get_hinting_flag()
        size = prop.get_size_in_points()
        key = (s, font, size, self.dpi, flags, _hashable(features), _hashable(language))
        glyphs = _layouts.get(key)
        if glyphs is None:
            items = font._layout(s, flags=flags, features=features, language=language)
            glyphs = tuple((it.ft_object, it.glyph_index, it.x, it.y) for it in items)
            _store(_layouts, key, glyphs)
        self._draw_text_glyphs_and_boxes(
            gc,
            x,
            y,
            angle,
            ((f, size, index, 0, 1, dx, dy) for f, index, dx, dy in glyphs),
            [],
        )

    def get_text_width_height_descent(
        self, s: str, prop: Any, ismath: Any
    ) -> tuple[float, float, float]:
        if ismath or not TEXT_CACHE_SUPPORTED:
            w, h, d = super().get_text_width_height_descent(s, prop, ismath)
            return (float(w), float(h), float(d))
        font = self._prepare_font(prop)
        key = (s, font, prop.get_size_in_points(), self.dpi, backend_agg.get_hinting_flag())
        extent = _metrics.get(key)
        if extent is None:
            w, h, d = super().get_text_width_height_descent(s, prop, ismath)
            extent = (float(w), float(h), float(d))
            _store(_metrics, key, extent)
        return extent


def _hashable(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_hashable(v) for v in value)
    return value


def _store(cache: dict[tuple[Any, ...], Any], key: tuple[Any, ...], value: Any) -> None:
    if len(cache) >= MAX_ENTRIES:
        cache.clear()
    cache[key] = value


class CachingCanvasAgg(FigureCanvasAgg):
    """matplotlib's Agg canvas drawing with a :class:`TextCachingRenderer` (a new one when the
    figure's pixel size or dpi changes, as matplotlib's canvas does)."""

    _caching_key: tuple[int, int, float] | None = None

    def get_renderer(self) -> RendererAgg:
        w, h = self.get_width_height(physical=True)
        key = (w, h, float(self.figure.dpi))
        if self._caching_key != key or not isinstance(self.renderer, TextCachingRenderer):
            self.renderer = TextCachingRenderer(w, h, self.figure.dpi)
            self._caching_key = key
        return self.renderer


def new_figure(width: float, height: float, dpi: float) -> Figure:
    """A figure of ``width x height`` inches at ``dpi`` on a :class:`CachingCanvasAgg`."""
    fig = Figure(figsize=(width, height), dpi=dpi)
    CachingCanvasAgg(fig)
    return fig
