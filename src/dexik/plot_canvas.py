"""The Agg canvas the figures are drawn on: matplotlib's, with every text string rendered once
and kept from one draw to the next, across figures; and a PNG writer for its pixels.

matplotlib 3.11 lays a string out (shapes it into glyphs with libraqm, ``FT2Font._layout``),
measures it (``FT2Font.set_text``) and rasterizes each glyph (``FT2Font._render_glyph``, at the
string's sub-pixel position) again every time it draws it: about 1 ms a string, a sixth of a
run's figures, for the same few hundred tick labels ("0", "10", ..., "t = 0.00 s") in figure
after figure. :class:`TextCachingRenderer` keeps, per ``(string, font, size, dpi, hinting,
features, language, angle, antialiasing)``, the glyph images of the string rendered with its
origin at a whole pixel, and its extent, and draws a string by pasting its glyph images with
the origin rounded to the nearest pixel (as matplotlib <= 3.10 placed whole strings): the same
pixels as matplotlib's where the origin is a whole pixel, the string moved by under half a pixel
elsewhere (``tests/test_plot_canvas.py`` checks both).

The cache uses private parts of matplotlib's Agg renderer (``_prepare_font``,
``_draw_text_glyphs_and_boxes``, ``FT2Font._layout``, ``_set_transform``, ``_render_glyph``:
matplotlib >= 3.11); with a matplotlib that lacks them (:data:`TEXT_CACHE_SUPPORTED` False)
every call goes to matplotlib unchanged. Mathtext and TeX strings are never cached.
"""

from __future__ import annotations

import logging
import math
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends import backend_agg
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure
from matplotlib.ft2font import FT2Font

from dexik.exceptions import DexikError

logger = logging.getLogger(__name__)

__all__ = [
    "TEXT_CACHE_SUPPORTED",
    "CachingCanvasAgg",
    "TextCachingRenderer",
    "cache_active",
    "new_figure",
    "write_png",
]

#: whether this matplotlib has the renderer internals the text cache draws through
TEXT_CACHE_SUPPORTED: bool = (
    all(hasattr(RendererAgg, name) for name in ("_prepare_font", "_draw_text_glyphs_and_boxes"))
    and all(hasattr(FT2Font, name) for name in ("_layout", "_set_transform", "_render_glyph"))
    and hasattr(backend_agg, "get_hinting_flag")
)

_checked: list[bool] = []  # [whether the cache draws what matplotlib draws], once a process


def cache_active() -> bool:
    """Whether strings are drawn from the cache: :data:`TEXT_CACHE_SUPPORTED`, and a probe (the
    first time it is asked in a process, a few ms) found the cached path drawing the same pixels
    as matplotlib's own for strings at whole-pixel origins. Any difference or error in the probe
    (a matplotlib whose private renderer parts changed meaning) turns the cache off for the
    process, with a log message: the figures are then drawn by matplotlib unchanged."""
    if not _checked:
        _checked.append(TEXT_CACHE_SUPPORTED and _probe())
    return _checked[0]


def _probe() -> bool:
    from matplotlib.transforms import IdentityTransform

    def pixels(canvas: type[FigureCanvasAgg]) -> Any:
        fig = Figure(figsize=(2.4, 0.9), dpi=100)
        canvas(fig)
        ident = IdentityTransform()
        fig.text(6, 12, "t = 1.00 s", transform=ident, va="baseline")
        fig.text(6, 52, "‖e‖ 10⁻¹⁶", transform=ident, va="baseline", size=13, weight="bold")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba()).copy()  # type: ignore[attr-defined]

    _checked.append(True)  # the probe's own cached figure draws through the cache
    try:
        same = bool(np.array_equal(pixels(FigureCanvasAgg), pixels(CachingCanvasAgg)))
    except Exception as exc:  # any failure of the private parts: no cache
        logger.info("figure text cache off: its probe failed (%s)", exc)
        same = False
    finally:
        _checked.clear()
        clear_cache()
    if not same:
        logger.info("figure text cache off: it draws other pixels than this matplotlib")
    return same


#: entries kept per cache before it is emptied (a run's figures use a few hundred strings)
MAX_ENTRIES = 8192

_Images = tuple[tuple[Any, int, int], ...]
_images: dict[tuple[Any, ...], _Images] = {}
_metrics: dict[tuple[Any, ...], tuple[float, float, float]] = {}
_heights: dict[tuple[Any, ...], tuple[float, float, float] | None] = {}


def cache_sizes() -> tuple[int, int]:
    """``(images, metrics)``: how many strings the text caches hold."""
    return len(_images), len(_metrics)


def clear_cache() -> None:
    """Empty the caches."""
    _images.clear()
    _metrics.clear()
    _heights.clear()


class TextCachingRenderer(RendererAgg):
    """matplotlib's Agg renderer with the glyph images and the extent of plain text strings
    cached, and the fonts' height metrics (see the module docstring); everything else is
    matplotlib's."""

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
        if ismath or not cache_active():
            super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
            return
        font = self._prepare_font(prop)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        flags = backend_agg.get_hinting_flag()
        size = prop.get_size_in_points()
        antialiased = bool(gc.get_antialiased())
        key = (
            s,
            font,
            size,
            self.dpi,
            flags,
            _hashable(features),
            _hashable(language),
            float(angle),
            antialiased,
        )
        images = _images.get(key)
        if images is None:
            items = font._layout(s, flags=flags, features=features, language=language)
            glyphs = [(it.ft_object, it.glyph_index, it.x, it.y) for it in items]
            images = _render_string(glyphs, size, self.dpi, angle, flags, antialiased)
            _store(_images, key, images)
        # the string's origin at a whole pixel (as matplotlib <= 3.10 placed strings): its
        # glyphs are then the cached images, shifted by whole pixels
        x0, y0 = round(x), round(y)
        for image, left, top in images:
            self._renderer.draw_text_image(image, x0 + left, y0 - top + image.shape[0], 0, gc)

    def get_text_width_height_descent(
        self, s: str, prop: Any, ismath: Any
    ) -> tuple[float, float, float]:
        if ismath or not cache_active():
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
        if not cache_active():  # None: matplotlib reads the tables itself
            return (None, None, 0.0)
        size = prop.get_size_in_points()
        font = self._prepare_font(prop)
        key = (font, size, self.dpi)
        if key not in _heights:
            _store(_heights, key, _font_height(font, size, self.dpi))
        height = _heights[key]
        return (None, None, 0.0) if height is None else height


def _render_string(
    glyphs: list[tuple[Any, int, float, float]],
    size: float,
    dpi: float,
    angle: float,
    flags: Any,
    antialiased: bool,
) -> _Images:
    """The glyph images of a laid-out string drawn with its origin at pixel (0, 0): what
    ``RendererAgg._draw_text_glyphs_and_boxes`` renders (the same FreeType transform and render
    mode), each ``(coverage (h, w) uint8, left, top)`` with ``left`` and ``top`` the image's
    offset from the origin in pixels (top upwards)."""
    from matplotlib.ft2font import RenderMode

    cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    matrix = (0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int)
    mode = RenderMode.NORMAL if antialiased else RenderMode.MONO
    out = []
    for font, index, dx, dy in glyphs:  # dy is upwards
        font.set_size(size, dpi)
        font._set_transform(
            matrix, [round(0x40 * (dx * cos - dy * sin)), round(0x40 * (dx * sin + dy * cos))]
        )
        bitmap = font._render_glyph(index, flags, mode)
        image = np.array(bitmap.buffer, dtype=np.uint8)
        if not antialiased:
            image *= 0xFF
        out.append((image, int(bitmap.left), int(bitmap.top)))
    return tuple(out)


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
    """Write an ``(h, w, 4)`` uint8 RGBA image (a canvas's ``buffer_rgba()``) as a PNG: 8-bit
    RGBA, every row unfiltered, zlib at ``level``, the resolution ``dpi`` in a pHYs chunk (PNG
    specification, ISO/IEC 15948).

    Pillow (what ``savefig`` uses) tries the five PNG row filters on every row and keeps the
    best: two thirds of its time for a figure (13 ms of 19 ms for an 880 x 440 one), for files
    about 5 % smaller than unfiltered rows give on plots, which are mostly flat colour. The rows
    are the canvas's own bytes behind a filter byte each (dropping the opaque alpha channel
    would cost a strided copy longer than zlib takes for the fourth byte)."""
    pixels = np.asarray(rgba)
    if pixels.ndim != 3 or pixels.shape[2] != 4 or pixels.dtype != np.uint8:
        raise DexikError(
            f"write_png({str(path)!r}): expected an (h, w, 4) uint8 RGBA image, got shape "
            f"{pixels.shape} of {pixels.dtype}"
        )
    h, w = pixels.shape[:2]
    rows = np.empty((h, 1 + 4 * w), dtype=np.uint8)
    rows[:, 0] = 0  # filter type 0 (None) for every row
    rows[:, 1:] = pixels.reshape(h, 4 * w)
    per_metre = round(dpi / 0.0254)
    data = b"".join(
        (
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
            _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
            _chunk(b"IDAT", zlib.compress(rows.data, level)),
            _chunk(b"IEND", b""),
        )
    )
    Path(path).write_bytes(data)
