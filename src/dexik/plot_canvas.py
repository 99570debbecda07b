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

import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends import backend_agg
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure

__all__ = [
    "TEXT_CACHE_SUPPORTED",
    "CachingCanvasAgg",
    "TextCachingRenderer",
    "new_figure",
    "write_png",
]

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
    """Empty the caches."""
    _layouts.clear()
    _metrics.clear()
    _heights.clear()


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

    def _get_font_height_metrics(self, prop: Any) -> tuple[float | None, float | None, float]:
        """The font's ascent, descent and line gap, which matplotlib >= 3.11 asks the renderer
        for before it lays out any text (and else reads from the font's tables itself, for
        every text at every draw: 0.2 ms each)."""
        size = prop.get_size_in_points()
        font = self._prepare_font(prop)
        key = (font, size, self.dpi)
        if key not in _heights:
            _store(_heights, key, _font_height(font, size, self.dpi))
        height = _heights[key]
        return (None, None, 0.0) if height is None else height


def _font_height(font: Any, size: float, dpi: float) -> tuple[float, float, float] | None:
    """``(ascent, descent, line gap)`` in pixels of ``font`` at ``size`` points and ``dpi``, from
    its OS/2 table, else its hhea table, as ``matplotlib.text.Text`` reads them (None: no
    table)."""
    for table_name, gap_key, ascent_key, descent_key in (
        ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
        ("hhea", "lineGap", "ascent", "descent"),
    ):
        table = font.get_sfnt_table(table_name)
        if table is None:
            continue
        scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * size * dpi / 72
        return (table[ascent_key] * scale, -table[descent_key] * scale, table[gap_key] * scale)
    return None


def _hashable(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_hashable(v) for v in value)
    return value


_heights: dict[tuple[Any, ...], tuple[float, float, float] | None] = {}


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


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path: str | Path, rgba: Any, dpi: float, level: int = 1) -> None:
    """Write the RGB channels of an opaque ``(h, w, 4)`` uint8 image (a canvas's
    ``buffer_rgba()``) as a PNG: 8-bit truecolour, every row unfiltered, zlib at ``level``, the
    resolution ``dpi`` in a pHYs chunk (PNG specification, ISO/IEC 15948).

    Pillow tries the five PNG row filters on every row and keeps the best: two thirds of its
    time for a figure (13 ms of 19 ms for an 880 x 440 one), for files about 5 % smaller than
    unfiltered rows give on plots, which are mostly flat colour. The alpha channel is dropped:
    the figures are opaque."""
    pixels = np.asarray(rgba)
    if pixels.ndim != 3 or pixels.shape[2] != 4 or pixels.dtype != np.uint8:
        raise ValueError(f"write_png: expected an (h, w, 4) uint8 image, got {pixels.shape}")
    h, w = pixels.shape[:2]
    rows = np.empty((h, 1 + 3 * w), dtype=np.uint8)
    rows[:, 0] = 0  # filter type 0 (None) for every row
    rows[:, 1:].reshape(h, w, 3)[...] = pixels[..., :3]
    per_metre = round(dpi / 0.0254)
    data = b"".join(
        (
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)),
            _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
            _chunk(b"IDAT", zlib.compress(rows.data, level)),
            _chunk(b"IEND", b""),
        )
    )
    Path(path).write_bytes(data)
