"""Strict, safe YAML 1.2 loading with exact error locations, ``--set`` overrides and dumping.

The loader reads the *event stream* of ruamel.yaml's parser and builds its own tree, so that
nothing but plain data is ever constructed:

* Only the YAML 1.2 core tags are accepted (``!!str``, ``!!int``, ``!!float``, ``!!bool``,
  ``!!null``, ``!!map``, ``!!seq`` and the non-specific ``!``). Any other tag, in particular
  ``!!python/...``, is a :class:`~dexik.exceptions.ConfigError` at its ``line:column``.
* Plain scalars are resolved with the YAML 1.2 *core schema* (YAML 1.2.2, section 10.3.2):

  ======  =====================================================================
  null    ``~``, ``null``, ``Null``, ``NULL`` or empty
  bool    ``true|True|TRUE|false|False|FALSE`` (``yes``, ``no``, ``on``, ``off`` are strings)
  int     ``[-+]?[0-9]+``, ``0o[0-7]+``, ``0x[0-9a-fA-F]+``
  float   ``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?`` (so ``1e-6`` is a float),
          ``[-+]?\\.(inf|Inf|INF)``, ``\\.(nan|NaN|NAN)``
  str     everything else
  ======  =====================================================================

* Duplicate keys are errors naming both lines. The merge key ``<<`` (a mapping or a list of
  mappings given by aliases) is supported; explicit keys win over merged ones, and earlier
  merged mappings win over later ones.
* Limits against hostile input: file size (``max_bytes``, 2 MiB), the number of nodes *after*
  alias expansion (``max_nodes``, 200 000; this stops "billion laughs" alias bombs while the
  document is read, long before anything is expanded) and the nesting depth (``max_depth``,
  also counted after alias expansion). Recursive aliases are refused.

Every value is wrapped in a read-only :class:`Node` that knows its file, its 1-based line and
column and its key path (``tasks[2].gain.scale``), so that later validation errors read::

    configs/x.yaml:12:7: tasks[2].gain.scale: expected a number > 0, got -3
"""

from __future__ import annotations

import dataclasses
import difflib
import io
import logging
import math
import os
import re
from collections.abc import Hashable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from ruamel.yaml import YAML
from ruamel.yaml import events as yaml_events
from ruamel.yaml.error import MarkedYAMLError, YAMLError
from ruamel.yaml.reader import ReaderError
from ruamel.yaml.representer import SafeRepresenter

from dexik.exceptions import ConfigError

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_NODES",
    "Node",
    "apply_overrides",
    "dump_yaml",
    "format_key_path",
    "load_yaml",
    "parse_key_path",
    "resolve_plain_scalar",
]

logger = logging.getLogger(__name__)

MAX_BYTES = 2 * 1024 * 1024
"""Default limit on the size of a YAML file or text, in bytes (2 MiB)."""
MAX_NODES = 200_000
"""Default limit on the number of nodes after alias expansion."""
MAX_DEPTH = 100
"""Default limit on the nesting depth of collections (after alias expansion)."""

Kind = Literal["mapping", "sequence", "scalar"]
KeyPart = Hashable  # a mapping key (usually str) or a sequence index (int)

_CORE = "tag:yaml.org,2002:"
_TAG_STR, _TAG_INT, _TAG_FLOAT = _CORE + "str", _CORE + "int", _CORE + "float"
_TAG_BOOL, _TAG_NULL = _CORE + "bool", _CORE + "null"
_TAG_MAP, _TAG_SEQ = _CORE + "map", _CORE + "seq"
_SCALAR_TAGS = {_TAG_STR, _TAG_INT, _TAG_FLOAT, _TAG_BOOL, _TAG_NULL}

# YAML 1.2 core schema, section 10.3.2 of the YAML 1.2.2 specification.
_RE_NULL = re.compile(r"~|null|Null|NULL|")
_RE_TRUE = re.compile(r"true|True|TRUE")
_RE_FALSE = re.compile(r"false|False|FALSE")
_RE_INT_DEC = re.compile(r"[-+]?[0-9]+")
_RE_INT_OCT = re.compile(r"0o[0-7]+")
_RE_INT_HEX = re.compile(r"0x[0-9a-fA-F]+")
_RE_FLOAT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")
_RE_INF = re.compile(r"[-+]?\.(inf|Inf|INF)")
_RE_NAN = re.compile(r"\.(nan|NaN|NAN)")

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")


# --------------------------------------------------------------------------------------------
# Scalars
# --------------------------------------------------------------------------------------------


def resolve_plain_scalar(text: str) -> Any:
    """Resolve an untagged plain scalar with the YAML 1.2 core schema.

    Returns ``None``, a ``bool``, an ``int``, a ``float`` or the ``str`` itself.

    >>> resolve_plain_scalar("1e-6"), resolve_plain_scalar("off"), resolve_plain_scalar("0x1f")
    (1e-06, 'off', 31)
    """
    if _RE_NULL.fullmatch(text):
        return None
    if _RE_TRUE.fullmatch(text):
        return True
    if _RE_FALSE.fullmatch(text):
        return False
    value = _as_int(text)
    if value is not None:
        return value
    value_f = _as_float(text)
    if value_f is not None:
        return value_f
    return text


def _as_int(text: str) -> int | None:
    if _RE_INT_DEC.fullmatch(text):
        return int(text, 10)
    if _RE_INT_OCT.fullmatch(text):
        return int(text[2:], 8)
    if _RE_INT_HEX.fullmatch(text):
        return int(text[2:], 16)
    return None


def _as_float(text: str) -> float | None:
    if _RE_FLOAT.fullmatch(text):
        return float(text)  # may overflow to +-inf, as the spec's "approximation" allows
    if _RE_INF.fullmatch(text):
        return -math.inf if text.startswith("-") else math.inf
    if _RE_NAN.fullmatch(text):
        return math.nan
    return None


def _short_tag(tag: str) -> str:
    """``tag:yaml.org,2002:python/object`` -> ``!!python/object``."""
    return "!!" + tag[len(_CORE) :] if tag.startswith(_CORE) else tag


def _tag_text(tag: Any) -> str | None:
    if tag is None:
        return None
    if isinstance(tag, str):
        return tag
    value = getattr(tag, "value", None)  # ruamel's Tag object in round-trip mode
    return value if isinstance(value, str) else str(tag)


# --------------------------------------------------------------------------------------------
# The internal tree
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Entry:
    """A mapping entry: the key's location and the value."""

    key_line: int | None
    key_column: int | None
    value: _Raw


@dataclass(frozen=True)
class _Raw:
    """One node of the parsed document (shared between the uses of an anchor).

    ``value`` is a ``dict[key, _Entry]`` for a mapping, a ``tuple[_Raw, ...]`` for a sequence
    and the Python value for a scalar. ``size`` counts the nodes of the subtree after alias
    expansion, ``depth`` its nesting depth (0 for a scalar).
    """

    kind: Kind
    value: Any
    file: str
    line: int | None
    column: int | None
    text: str | None = None  # source text of a scalar
    style: str | None = None  # None (plain), "'", '"', '|', '>' for scalars
    tag: str | None = None  # explicit tag as written, if any
    size: int = 1
    depth: int = 0
    alias: str | None = None  # "*name (anchored at line L, column C)" when reached via alias
    flow: bool = False  # collections written in flow style ([...], {...})


def _raw_from_data(data: Any, file: str, _stack: tuple[int, ...] = ()) -> _Raw:
    """Wrap plain Python data (dict, list/tuple, scalars) into the internal tree."""
    if id(data) in _stack:
        raise ConfigError("recursive data cannot be wrapped into a configuration node", path=file)
    if isinstance(data, Mapping):
        stack = (*_stack, id(data))
        entries = {k: _Entry(None, None, _raw_from_data(v, file, stack)) for k, v in data.items()}
        return _collection("mapping", entries, file, None, None)
    if isinstance(data, (list, tuple)):
        stack = (*_stack, id(data))
        items = tuple(_raw_from_data(v, file, stack) for v in data)
        return _collection("sequence", items, file, None, None)
    return _Raw("scalar", _plain_scalar(data, file), file, None, None)


def _collection(
    kind: Kind, value: Any, file: str, line: int | None, column: int | None, **kw: Any
) -> _Raw:
    children = [e.value for e in value.values()] if kind == "mapping" else list(value)
    size = 1 + sum(c.size for c in children)
    depth = 1 + max((c.depth for c in children), default=0)
    return _Raw(kind, value, file, line, column, size=size, depth=depth, **kw)


def _plain_scalar(value: Any, file: str) -> Any:
    if value is None or type(value) in (bool, int, float, str):
        return value
    item = getattr(value, "item", None)  # numpy scalars
    if callable(item):
        try:
            converted = item()
        except (TypeError, ValueError):
            converted = value
        if converted is None or type(converted) in (bool, int, float, str):
            return converted
    for kind in (bool, int, float, str):  # subclasses (IntEnum, str enums, ...)
        if isinstance(value, kind):
            return kind(value)
    raise ConfigError(
        f"cannot use a value of type {type(value).__name__} in a configuration "
        "(expected null, bool, int, float, str, list or mapping)",
        path=file,
    )


# --------------------------------------------------------------------------------------------
# Key paths
# --------------------------------------------------------------------------------------------


def format_key_path(parts: Iterable[KeyPart]) -> str:
    """Format key parts as ``tasks[2].gain.scale`` (odd keys as ``["a.b"]``)."""
    out = ""
    for part in parts:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        elif isinstance(part, str) and _IDENT.fullmatch(part):
            out += f".{part}" if out else part
        else:
            text = part if isinstance(part, str) else repr(part)
            out += "[" + _double_quoted(text) + "]"
    return out


def _double_quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


_PATH_TOKEN = re.compile(
    r"""\.?(?P<key>[^.\[\]=\s"']+)"""
    r"""|\[\s*(?P<index>-?[0-9]+)\s*\]"""
    r"""|\[\s*"(?P<dq>(?:[^"\\]|\\.)*)"\s*\]"""
    r"""|\[\s*'(?P<sq>[^']*)'\s*\]"""
)


def parse_key_path(text: str, *, origin: str | None = None) -> tuple[KeyPart, ...]:
    """Parse ``tasks[2].gain.scale`` (or ``a["x.y"]``) into ``("tasks", 2, "gain", "scale")``."""
    parts: list[KeyPart] = []
    pos = 0
    text = text.strip()
    if not text:
        raise ConfigError(
            "empty key path (expected e.g. simulation.dt or tasks[1].gain)", path=origin
        )
    while pos < len(text):
        match = _PATH_TOKEN.match(text, pos)
        if match is None or (match.group("key") is not None and pos == 0 and text[0] == "."):
            raise ConfigError(
                f"malformed key path {text!r} at character {pos + 1} "
                "(expected keys separated by '.', indices as [N], odd keys as [\"...\"])",
                path=origin,
            )
        if match.group("key") is not None:
            if pos > 0 and text[pos] != ".":
                raise ConfigError(
                    f"malformed key path {text!r} at character {pos + 1} (missing '.')",
                    path=origin,
                )
            parts.append(match.group("key"))
        elif match.group("index") is not None:
            parts.append(int(match.group("index")))
        elif match.group("dq") is not None:
            parts.append(re.sub(r"\\(.)", r"\1", match.group("dq")))
        else:
            parts.append(match.group("sq"))
        pos = match.end()
    return tuple(parts)


# --------------------------------------------------------------------------------------------
# Node
# --------------------------------------------------------------------------------------------


class Node:
    """A read-only view of one value of a loaded document, with its location.

    Attributes (read-only properties): ``kind`` (``"mapping"``, ``"sequence"``, ``"scalar"``),
    ``file`` (the file name, or ``--set KEY=VALUE`` for an overridden value), ``line`` and
    ``column`` (1-based; ``None`` when the value has no source text), ``parts`` (the key path as
    a tuple) and ``path`` (the key path as text, ``tasks[2].gain.scale``; ``""`` at the root).

    A mapping node supports ``node["key"]``, ``in``, ``len``, ``keys()``, ``items()`` and
    ``values()`` (children are :class:`Node`); a sequence node supports ``node[i]``, ``len``
    and iteration over its item nodes; a scalar node has ``.scalar``. ``to_python()`` returns
    plain data (aliases expanded into independent copies).
    """

    __slots__ = ("_parts", "_raw")
    _raw: _Raw
    _parts: tuple[KeyPart, ...]

    def __init__(self, raw: _Raw, parts: tuple[KeyPart, ...] = ()) -> None:
        object.__setattr__(self, "_raw", raw)
        object.__setattr__(self, "_parts", tuple(parts))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Node is read-only")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Node is read-only")

    @classmethod
    def from_data(cls, data: Any, *, filename: str = "<data>") -> Node:
        """Wrap plain Python data (no line numbers; errors name ``filename``)."""
        if isinstance(data, Node):
            return data
        return cls(_raw_from_data(data, filename))

    # -- location ------------------------------------------------------------------------
    @property
    def kind(self) -> Kind:
        return self._raw.kind

    @property
    def file(self) -> str:
        return self._raw.file

    @property
    def line(self) -> int | None:
        return self._raw.line

    @property
    def column(self) -> int | None:
        return self._raw.column

    @property
    def parts(self) -> tuple[KeyPart, ...]:
        return self._parts

    @property
    def path(self) -> str:
        return format_key_path(self._parts)

    @property
    def alias(self) -> str | None:
        """``"*name (anchored at line L, column C)"`` if this value was reached via an alias."""
        return self._raw.alias

    @property
    def style(self) -> str | None:
        """Scalar style: ``None`` (plain), ``"'"``, ``'"'``, ``"|"``, ``">"``."""
        return self._raw.style

    @property
    def tag(self) -> str | None:
        """The explicit tag as written (short form, e.g. ``!!str``), or ``None``."""
        return None if self._raw.tag is None else _short_tag(self._raw.tag)

    @property
    def text(self) -> str | None:
        """The source text of a scalar (``None`` for collections and wrapped data)."""
        return self._raw.text

    @property
    def is_mapping(self) -> bool:
        return self._raw.kind == "mapping"

    @property
    def is_sequence(self) -> bool:
        return self._raw.kind == "sequence"

    @property
    def is_scalar(self) -> bool:
        return self._raw.kind == "scalar"

    @property
    def is_null(self) -> bool:
        return self._raw.kind == "scalar" and self._raw.value is None

    def location(self) -> str:
        """``file:line:column`` (as much as is known)."""
        out = self.file
        if self.line is not None:
            out += f":{self.line}"
            if self.column is not None:
                out += f":{self.column}"
        return out

    def error(self, message: str, *, key: KeyPart | None = None) -> ConfigError:
        """A :class:`ConfigError` located at this node (or at the key ``key`` of a mapping)."""
        if key is not None and self.is_mapping and key in self._raw.value:
            entry: _Entry = self._raw.value[key]
            line, column = entry.key_line, entry.key_column
            file = self.file if line is not None else entry.value.file
            return ConfigError(
                message,
                path=file,
                line=line,
                column=column,
                key=format_key_path((*self._parts, key)),
            )
        return ConfigError(
            message, path=self.file, line=self.line, column=self.column, key=self.path or None
        )

    def key_location(self, key: KeyPart) -> tuple[str, int | None, int | None]:
        """``(file, line, column)`` of the key ``key`` of this mapping."""
        entry = self._entries()[key]
        if entry.key_line is None:
            return entry.value.file, None, None
        return self.file, entry.key_line, entry.key_column

    # -- access --------------------------------------------------------------------------
    @property
    def scalar(self) -> Any:
        """The value of a scalar node (``None``, bool, int, float or str)."""
        if self._raw.kind != "scalar":
            raise self.error(f"expected a single value, got {self.describe()}")
        return self._raw.value

    def _entries(self) -> dict[Any, _Entry]:
        if self._raw.kind != "mapping":
            raise self.error(f"expected a mapping, got {self.describe()}")
        entries: dict[Any, _Entry] = self._raw.value
        return entries

    def _items(self) -> tuple[_Raw, ...]:
        if self._raw.kind != "sequence":
            raise self.error(f"expected a list, got {self.describe()}")
        items: tuple[_Raw, ...] = self._raw.value
        return items

    def __getitem__(self, key: KeyPart) -> Node:
        if self._raw.kind == "sequence" and isinstance(key, int) and not isinstance(key, bool):
            items = self._items()
            if not -len(items) <= key < len(items):
                raise self.error(f"index {key} out of range for a list of {len(items)} items")
            index = key % len(items)
            return Node(items[index], (*self._parts, index))
        entries = self._entries()
        if key not in entries:
            raise self.error(f"missing key {key!r}{_suggest(key, list(entries))}")
        return Node(entries[key].value, (*self._parts, key))

    def get(self, key: KeyPart, default: Any = None) -> Any:
        """The child node at ``key`` of a mapping, or ``default`` when absent."""
        entries = self._entries()
        if key not in entries:
            return default
        return Node(entries[key].value, (*self._parts, key))

    def __contains__(self, key: object) -> bool:
        return self._raw.kind == "mapping" and key in self._raw.value

    def __len__(self) -> int:
        if self._raw.kind == "scalar":
            raise self.error(f"expected a mapping or a list, got {self.describe()}")
        return len(self._raw.value)

    def __iter__(self) -> Iterator[Any]:
        """Keys of a mapping, item nodes of a sequence."""
        if self._raw.kind == "mapping":
            return iter(list(self._raw.value))
        return iter([Node(item, (*self._parts, i)) for i, item in enumerate(self._items())])

    def keys(self) -> list[Any]:
        return list(self._entries())

    def values(self) -> list[Node]:
        return [Node(e.value, (*self._parts, k)) for k, e in self._entries().items()]

    def items(self) -> list[tuple[Any, Node]]:
        return [(k, Node(e.value, (*self._parts, k))) for k, e in self._entries().items()]

    def to_python(self) -> Any:
        """Plain data: ``dict`` / ``list`` / scalars; aliases become independent copies."""
        return _to_python(self._raw)

    def describe(self) -> str:
        """A short description of the value, for messages: ``a mapping``, ``-3``, ``'off'``."""
        return describe_raw(self._raw)

    def __repr__(self) -> str:
        where = self.location()
        return f"Node({self.kind} at {where}{' ' + self.path if self.path else ''})"


def _to_python(raw: _Raw) -> Any:
    if raw.kind == "mapping":
        return {k: _to_python(e.value) for k, e in raw.value.items()}
    if raw.kind == "sequence":
        return [_to_python(item) for item in raw.value]
    return raw.value


def describe_raw(raw: _Raw) -> str:
    """How a value is shown after "got" in messages."""
    if raw.kind == "mapping":
        return "a mapping" if raw.value else "an empty mapping {}"
    if raw.kind == "sequence":
        n = len(raw.value)
        return f"a list of {n} item{'s' if n != 1 else ''}"
    return describe_value(raw.value, text=raw.text)


def describe_value(value: Any, *, text: str | None = None) -> str:
    """YAML-like rendering of a scalar for messages (strings quoted, ``.nan``, ``null``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        shown = value if len(value) <= 60 else value[:57] + "..."
        return repr(shown)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
    if text is not None and len(text) <= 60:
        return text
    return repr(value)


def _suggest(key: Any, valid: Sequence[Any], *, limit: int = 20) -> str:
    """``"; did you mean 'dt'? valid keys: dt, duration"`` (or ``""`` when nothing is valid)."""
    names = [str(v) for v in valid]
    if not names:
        return " (the mapping is empty)"
    close = difflib.get_close_matches(str(key), names, n=3, cutoff=0.6)
    out = ""
    if close:
        out += "; did you mean " + " or ".join(repr(c) for c in close) + "?"
    shown = ", ".join(names[:limit]) + (", ..." if len(names) > limit else "")
    return out + f" (valid keys: {shown})"


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


@dataclass
class _Frame:
    kind: Kind
    line: int
    column: int
    tag: str | None
    anchor: str | None
    flow: bool
    items: list[_Raw] = field(default_factory=list)
    # mapping state: ordered ops ("key", key, entry) | ("merge", sources); explicit key locations
    ops: list[tuple[Any, ...]] = field(default_factory=list)
    explicit: dict[Any, tuple[int | None, int | None]] = field(default_factory=dict)
    pending: tuple[Any, _Raw, bool] | None = None  # (key, key raw, is merge key)


class _Builder:
    """Builds the :class:`_Raw` tree from parser events, enforcing every limit on the way."""

    def __init__(self, file: str, max_nodes: int, max_depth: int) -> None:
        self.file = file
        self.max_nodes = max_nodes
        self.max_depth = max_depth
        self.stack: list[_Frame] = []
        self.anchors: dict[str, _Raw] = {}
        self.count = 0
        self.root: _Raw | None = None
        self.documents = 0
        self.previous_end: tuple[int, int] = (1, 1)  # where the previous event ended (1-based)

    # -- errors --------------------------------------------------------------------------
    def _path(self, extra: tuple[KeyPart, ...] = ()) -> str | None:
        parts: list[KeyPart] = []
        for frame in self.stack:
            if frame.kind == "sequence":
                parts.append(len(frame.items))
            elif frame.pending is not None:
                parts.append(frame.pending[0])
            else:
                break
        text = format_key_path((*parts, *extra))
        if len(text) > 120:  # keep both ends, cut between parts: a.b[0][0]...[0][0]
            head, tail = text[:50], text[-50:]
            head = head[: max(head.rfind("["), head.rfind("."), 1)]
            tail = tail[min((i for i in (tail.find("["), tail.find(".")) if i >= 0), default=0) :]
            text = head + "..." + tail
        return text or None

    def fail(
        self, message: str, line: int | None, column: int | None, *, extra: tuple[KeyPart, ...] = ()
    ) -> ConfigError:
        return ConfigError(message, path=self.file, line=line, column=column, key=self._path(extra))

    # -- events --------------------------------------------------------------------------
    def feed(self, event: Any) -> None:
        mark = event.start_mark
        line, column = mark.line + 1, mark.column + 1
        previous_end = self.previous_end
        end = getattr(event, "end_mark", None)
        if end is not None:
            self.previous_end = (end.line + 1, end.column + 1)
        if (
            isinstance(event, yaml_events.ScalarEvent)
            and event.value == ""
            and not event.style
            and event.tag is None
        ):
            # An empty value (``key:`` with nothing after it) starts where the next token is,
            # often lines below; locate it where the text before it ends (at the ':').
            line, column = previous_end
        if isinstance(event, yaml_events.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise self.fail(
                    "expected a single YAML document, found a second one "
                    "(remove the '---' separator or split the file)",
                    line,
                    column,
                )
            version = getattr(event, "version", None)
            if version is not None and tuple(version) != (1, 2):
                raise self.fail(
                    f"unsupported %YAML {'.'.join(map(str, version))} directive: "
                    "dexik reads YAML 1.2 only (remove the directive)",
                    line,
                    column,
                )
        elif isinstance(event, yaml_events.ScalarEvent):
            self._count(1, line, column)
            raw = self._scalar(event, line, column)
            self._register(event.anchor, raw)
            self._add(raw)
        elif isinstance(event, yaml_events.AliasEvent):
            self._alias(event.anchor, line, column)
        elif isinstance(event, (yaml_events.SequenceStartEvent, yaml_events.MappingStartEvent)):
            kind: Kind = (
                "sequence" if isinstance(event, yaml_events.SequenceStartEvent) else "mapping"
            )
            self._count(1, line, column)
            tag = _tag_text(event.tag)
            expected_tag = _TAG_SEQ if kind == "sequence" else _TAG_MAP
            if tag not in (None, "!", expected_tag):
                raise self._tag_error(tag, line, column, kind)
            if len(self.stack) + 1 > self.max_depth:
                raise self.fail(
                    f"collections nested deeper than the limit of {self.max_depth} levels",
                    line,
                    column,
                )
            explicit_tag = None if tag in (None, "!") else tag
            self.stack.append(
                _Frame(kind, line, column, explicit_tag, event.anchor, bool(event.flow_style))
            )
        elif isinstance(event, (yaml_events.SequenceEndEvent, yaml_events.MappingEndEvent)):
            frame = self.stack.pop()
            raw = self._close(frame)
            self._register(frame.anchor, raw)
            self._add(raw)

    def _count(self, n: int, line: int, column: int, what: str = "") -> None:
        self.count += n
        if self.count > self.max_nodes:
            raise self.fail(
                f"the document has more than {self.max_nodes} nodes after alias expansion"
                f"{what} (alias bomb?); simplify it or raise max_nodes",
                line,
                column,
            )

    def _register(self, anchor: str | None, raw: _Raw) -> None:
        if anchor is not None:
            self.anchors[anchor] = raw

    def _alias(self, name: str, line: int, column: int) -> None:
        target = self.anchors.get(name)
        if target is None:
            if any(frame.anchor == name for frame in self.stack):
                raise self.fail(
                    f"recursive alias *{name}: it refers to a collection that contains it",
                    line,
                    column,
                )
            raise self.fail(f"undefined alias *{name} (no anchor &{name} before it)", line, column)
        self._count(target.size, line, column, f" (alias *{name} expands to {target.size} nodes)")
        if len(self.stack) + target.depth > self.max_depth:
            raise self.fail(
                f"alias *{name} nests collections deeper than the limit of {self.max_depth}",
                line,
                column,
            )
        where = (
            f" (anchored at line {target.line}, column {target.column})"
            if target.line is not None
            else ""
        )
        raw = dataclasses.replace(target, line=line, column=column, alias=f"*{name}{where}")
        self._add(raw)

    def _tag_error(self, tag: str, line: int, column: int, kind: str) -> ConfigError:
        short = _short_tag(tag)
        if short.startswith("!!python"):
            why = "python tags are never constructed (safe loading)"
        elif tag.startswith(_CORE):
            why = f"not a YAML 1.2 core tag for a {kind}"
        else:
            why = "unknown tag"
        return self.fail(
            f"tag {short} is not allowed: {why}; allowed tags: "
            "!!str, !!int, !!float, !!bool, !!null, !!map, !!seq",
            line,
            column,
        )

    def _scalar(self, event: Any, line: int, column: int) -> _Raw:
        text: str = event.value
        tag = _tag_text(event.tag)
        style = event.style or None
        if tag is None:
            value = resolve_plain_scalar(text) if style is None else text
            explicit = None
        elif tag == "!":
            value, explicit = text, None
        elif tag in _SCALAR_TAGS:
            value, explicit = self._tagged_scalar(tag, text, line, column), tag
        else:
            raise self._tag_error(tag, line, column, "scalar")
        return _Raw("scalar", value, self.file, line, column, text=text, style=style, tag=explicit)

    def _tagged_scalar(self, tag: str, text: str, line: int, column: int) -> Any:
        result: Any
        if tag == _TAG_STR:
            return text
        if tag == _TAG_INT:
            result = _as_int(text)
        elif tag == _TAG_FLOAT:
            as_int = _as_int(text)
            result = float(as_int) if as_int is not None else _as_float(text)
        elif tag == _TAG_BOOL:
            result = (
                True if _RE_TRUE.fullmatch(text) else False if _RE_FALSE.fullmatch(text) else None
            )
            if result is None:
                raise self.fail(
                    f"{text!r} is not a YAML 1.2 bool (expected true or false)", line, column
                )
            return result
        else:  # null
            if not _RE_NULL.fullmatch(text):
                raise self.fail(
                    f"{text!r} is not a YAML 1.2 null (expected null or ~)", line, column
                )
            return None
        if result is None:
            raise self.fail(f"{text!r} is not a valid {_short_tag(tag)} value", line, column)
        return result

    def _add(self, raw: _Raw) -> None:
        if not self.stack:
            self.root = raw
            return
        frame = self.stack[-1]
        if frame.kind == "sequence":
            frame.items.append(raw)
            return
        if frame.pending is None:
            self._add_key(frame, raw)
            return
        key, _key_raw, is_merge = frame.pending
        if is_merge:
            frame.ops.append(("merge", self._merge_sources(raw)))
        else:
            frame.ops.append(("key", key, _Entry(_key_raw.line, _key_raw.column, raw)))
        frame.pending = None

    def _add_key(self, frame: _Frame, raw: _Raw) -> None:
        if raw.kind != "scalar":
            raise self.fail(
                f"mapping keys must be single values, got {describe_raw(raw)} as a key",
                raw.line,
                raw.column,
            )
        key = raw.value
        is_merge = key == "<<" and raw.style is None and raw.tag is None and raw.alias is None
        try:
            hash(key)
        except TypeError:  # pragma: no cover - scalars are always hashable
            raise self.fail(f"unhashable mapping key {key!r}", raw.line, raw.column) from None
        if key in frame.explicit:
            first_line, first_column = frame.explicit[key]
            raise self.fail(
                f"duplicate key {describe_value(key, text=raw.text)}: first defined at line "
                f"{first_line}, column {first_column}, again at line {raw.line}, column "
                f"{raw.column}",
                raw.line,
                raw.column,
                extra=(key,),
            )
        frame.explicit[key] = (raw.line, raw.column)
        frame.pending = (key, raw, is_merge)

    def _merge_sources(self, raw: _Raw) -> list[_Raw]:
        if raw.kind == "mapping":
            return [raw]
        if raw.kind == "sequence" and all(item.kind == "mapping" for item in raw.value):
            return list(raw.value)
        raise self.fail(
            f"the merge key '<<' needs a mapping or a list of mappings, got {describe_raw(raw)}",
            raw.line,
            raw.column,
        )

    def _close(self, frame: _Frame) -> _Raw:
        if frame.kind == "sequence":
            return _collection(
                "sequence",
                tuple(frame.items),
                self.file,
                frame.line,
                frame.column,
                tag=frame.tag,
                flow=frame.flow,
            )
        explicit = {op[1] for op in frame.ops if op[0] == "key"}
        entries: dict[Any, _Entry] = {}
        for op in frame.ops:
            if op[0] == "key":
                entries[op[1]] = op[2]
                continue
            for source in op[1]:
                for key, entry in source.value.items():
                    if key not in explicit and key not in entries:
                        entries[key] = entry
        return _collection(
            "mapping", entries, self.file, frame.line, frame.column, tag=frame.tag, flow=frame.flow
        )


def _line_column(text: str, position: int) -> tuple[int, int]:
    before = text[:position]
    line = before.count("\n") + 1
    column = position - (before.rfind("\n") + 1) + 1
    return line, column


def _read_source(
    source: str | bytes | os.PathLike[str], filename: str | None, max_bytes: int
) -> tuple[str, str]:
    """Return ``(text, display name)``, enforcing the size limit before parsing."""
    path: str | None = None
    if isinstance(source, os.PathLike):
        path = os.fspath(source)
    elif (
        isinstance(source, str)
        and "\n" not in source
        and (source.endswith((".yaml", ".yml")) or os.path.isfile(source))
    ):
        path = source
    if path is not None:
        name = filename or path
        try:
            size = os.path.getsize(path)
            if size > max_bytes:
                raise ConfigError(
                    f"file is {size} bytes, larger than the limit of {max_bytes} bytes",
                    path=name,
                )
            with open(path, "rb") as handle:
                data = handle.read(max_bytes + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read the file: {exc.strerror or exc}", path=name) from exc
    else:
        name = filename or "<string>"
        if isinstance(source, str):
            if len(source) > max_bytes:
                raise ConfigError(f"text is longer than the limit of {max_bytes} bytes", path=name)
            data = source.encode("utf-8", errors="surrogatepass")
        elif isinstance(source, (bytes, bytearray)):
            data = bytes(source)
        else:
            raise ConfigError(
                f"expected a path, YAML text or bytes, got {type(source).__name__}", path=name
            )
    if len(data) > max_bytes:
        raise ConfigError(
            f"{'file' if path else 'text'} is larger than the limit of {max_bytes} bytes",
            path=name,
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        good = data[: exc.start].decode("utf-8-sig", errors="replace")
        line, column = _line_column(good, len(good))
        raise ConfigError(
            f"the file is not valid UTF-8 (byte 0x{data[exc.start]:02x})",
            path=name,
            line=line,
            column=column,
        ) from exc
    return text, name


def _syntax_hint(problem: str) -> str:
    """What usually causes a parser's ``problem``, as a parenthesized hint (or ``""``)."""
    if "'\\t'" in problem:
        return " (YAML does not allow tabs for indentation: indent with spaces)"
    if "mapping values are not allowed" in problem:
        return (
            " (a key indented deeper than the keys above it, or a ': ' inside a plain value: "
            "fix the indentation or quote the value)"
        )
    return ""


def _syntax_error(exc: YAMLError, text: str, name: str, *, key: str | None = None) -> ConfigError:
    if isinstance(exc, MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        reason = str(exc.problem or "syntax error")
        reason += _syntax_hint(reason)
        if exc.context:
            context = str(exc.context)
            if exc.context_mark is not None:
                context += f" started at line {exc.context_mark.line + 1}, column "
                context += f"{exc.context_mark.column + 1}"
            reason += f" ({context})"
        return ConfigError(
            "YAML syntax error: " + reason.replace("\n", " "),
            path=name,
            line=mark.line + 1,
            column=mark.column + 1,
            key=key,
        )
    if isinstance(exc, ReaderError):
        line, column = _line_column(text, int(exc.position))
        char = exc.character
        shown = f"#x{char:04x}" if isinstance(char, int) else repr(char)
        return ConfigError(
            f"YAML syntax error: unacceptable character {shown}: {exc.reason}",
            path=name,
            line=line,
            column=column,
        )
    first = str(exc).strip().splitlines()
    return ConfigError(f"YAML syntax error: {first[0] if first else type(exc).__name__}", path=name)


def _parse(text: str, name: str, max_nodes: int, max_depth: int) -> _Raw:
    yaml = YAML(typ="safe", pure=True)
    builder = _Builder(name, max_nodes, max_depth)
    try:
        for event in yaml.parse(text):
            builder.feed(event)
    except YAMLError as exc:
        # the key path where the parser was when it gave up: the value it was reading
        raise _syntax_error(exc, text, name, key=builder._path()) from None
    except RecursionError:  # pragma: no cover - the parser is not recursive; defensive
        raise ConfigError("the document is nested too deeply", path=name) from None
    if builder.root is None:  # empty document
        return _Raw("scalar", None, name, 1, 1, text="")
    return builder.root


def load_yaml(
    path_or_text: str | bytes | os.PathLike[str],
    *,
    filename: str | None = None,
    max_bytes: int = MAX_BYTES,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> Node:
    """Load one YAML 1.2 document safely into a :class:`Node`.

    ``path_or_text`` is a path (``os.PathLike``, or a one-line ``str`` that ends in ``.yaml`` /
    ``.yml`` or names an existing file), YAML text (any other ``str``) or UTF-8 ``bytes``.
    ``filename`` replaces the name shown in messages (default: the path, or ``<string>``).

    Raises :class:`~dexik.exceptions.ConfigError` (with file, line and column) on syntax
    errors, disallowed tags, duplicate keys, undefined or recursive aliases, more than one
    document, and when a limit is exceeded. An empty document gives a null node.
    """
    text, name = _read_source(path_or_text, filename, max_bytes)
    raw = _parse(text, name, max_nodes, max_depth)
    logger.debug("loaded %s: %d nodes after alias expansion", name, raw.size)
    return Node(raw)


# --------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------


def _reorigin(raw: _Raw, origin: str) -> _Raw:
    """The same value with no source location and ``origin`` as its file."""
    if raw.kind == "mapping":
        value: Any = {
            k: _Entry(None, None, _reorigin(e.value, origin)) for k, e in raw.value.items()
        }
    elif raw.kind == "sequence":
        value = tuple(_reorigin(item, origin) for item in raw.value)
    else:
        value = raw.value
    return dataclasses.replace(raw, value=value, file=origin, line=None, column=None, alias=None)


def _parse_override_value(text: str, origin: str) -> _Raw:
    try:
        raw = _parse(text, origin, MAX_NODES, MAX_DEPTH)
    except ConfigError as exc:
        where = f" at character {exc.column} of the value" if exc.column is not None else ""
        raise ConfigError(f"{exc.reason}{where}", path=origin) from None
    if raw.kind != "scalar" and not raw.flow:
        raise ConfigError(
            f"the value {text.strip()!r} must be a single YAML value or a flow collection "
            "([a, b] or {k: v}); quote it to pass a string",
            path=origin,
        )
    return _reorigin(raw, origin)


def _set_path(
    raw: _Raw,
    parts: tuple[KeyPart, ...],
    depth: int,
    new: _Raw,
    *,
    origin: str,
    prefix: tuple[KeyPart, ...],
    allow_new: bool,
) -> _Raw:
    if depth == len(parts):
        return new
    part = parts[depth]
    here = format_key_path((*prefix, *parts[:depth])) or "the top level"
    defined = f" (at {Node(raw).location()})" if raw.line is not None else ""
    if raw.kind == "mapping":
        entries: dict[Any, _Entry] = raw.value
        if part not in entries:
            if allow_new and all(isinstance(p, str) for p in parts[depth:]):
                sub = new
                for name in reversed(parts[depth + 1 :]):
                    sub = _collection(
                        "mapping", {name: _Entry(None, None, sub)}, origin, None, None
                    )
                updated = dict(entries)
                updated[part] = _Entry(None, None, sub)
                return _collection(
                    "mapping", updated, raw.file, raw.line, raw.column, tag=raw.tag, flow=raw.flow
                )
            what = f"index [{part}]" if isinstance(part, int) else f"key {part!r}"
            raise ConfigError(
                f"unknown {what} in {here}{defined}{_suggest(part, list(entries))}",
                path=origin,
            )
        entry = entries[part]
        child = _set_path(
            entry.value,
            parts,
            depth + 1,
            new,
            origin=origin,
            prefix=prefix,
            allow_new=allow_new,
        )
        updated = dict(entries)
        updated[part] = _Entry(entry.key_line, entry.key_column, child)
        return _collection(
            "mapping", updated, raw.file, raw.line, raw.column, tag=raw.tag, flow=raw.flow
        )
    if raw.kind == "sequence":
        items: tuple[_Raw, ...] = raw.value
        if not isinstance(part, int) or isinstance(part, bool):
            raise ConfigError(
                f"{here}{defined} is a list of {len(items)} items: use an index such as "
                f"{format_key_path((*prefix, *parts[:depth], 0))}, not the key {part!r}",
                path=origin,
            )
        if not -len(items) <= part < len(items):
            valid = f"valid indices: 0..{len(items) - 1}" if items else "the list is empty"
            raise ConfigError(
                f"index [{part}] out of range in {here}{defined}: {len(items)} items ({valid})",
                path=origin,
            )
        index = part % len(items)
        child = _set_path(
            items[index], parts, depth + 1, new, origin=origin, prefix=prefix, allow_new=allow_new
        )
        new_items = (*items[:index], child, *items[index + 1 :])
        return _collection(
            "sequence", new_items, raw.file, raw.line, raw.column, tag=raw.tag, flow=raw.flow
        )
    raise ConfigError(
        f"cannot go into {here}{defined}: it is a single value ({describe_raw(raw)}), "
        "not a mapping or a list",
        path=origin,
    )


def apply_overrides(node_or_data: Any, overrides: Iterable[str], *, allow_new: bool = False) -> Any:
    """Apply command-line ``--set KEY=VALUE`` overrides and return the updated configuration.

    ``KEY`` is a key path (``simulation.dt``, ``tasks[1].gain.scale``, ``a["odd.key"]``),
    relative to the given node; ``VALUE`` is parsed as one YAML 1.2 scalar or flow collection
    (``0.01``, ``osqp``, ``[1, 2, 3]``, ``{scale: 5}``, ``null``). A whole subtree is replaced,
    never merged. Unknown keys and out-of-range indices are errors naming the valid keys and the
    closest ones. With ``allow_new=True`` missing keys (not indices) are created instead, with
    mappings for the missing intermediate keys; leave the rejection of misspelt keys to schema
    validation then.

    A :class:`Node` in gives a new :class:`Node` out (the input is unchanged; other uses of an
    aliased value are unaffected); plain data in gives plain data out. Overridden values report
    ``--set KEY=VALUE`` as their file in later error messages.
    """
    if isinstance(overrides, str):
        overrides = [overrides]
    as_node = isinstance(node_or_data, Node)
    root = node_or_data if as_node else Node.from_data(node_or_data)
    raw = root._raw
    for item in overrides:
        origin = f"--set {item}"
        key_text, sep, value_text = item.partition("=")
        if not sep:
            raise ConfigError(
                "expected KEY=VALUE (e.g. simulation.dt=0.01), found no '='", path=origin
            )
        parts = parse_key_path(key_text, origin=origin)
        new = _parse_override_value(value_text, origin)
        raw = _set_path(raw, parts, 0, new, origin=origin, prefix=root.parts, allow_new=allow_new)
        logger.debug("override %s applied", item)
    result = Node(raw, root.parts)
    return result if as_node else result.to_python()


# --------------------------------------------------------------------------------------------
# Dumping
# --------------------------------------------------------------------------------------------

_RE_YAML11_AMBIGUOUS = re.compile(
    r"(y|Y|yes|Yes|YES|n|N|no|No|NO|on|On|ON|off|Off|OFF|=|<<)"  # YAML 1.1 bools, value, merge
    r"|[-+.]?[0-9].*"  # anything number-like: sexagesimal, 0b.., 1_000, dates, versions
    r"|[-+]?\.(inf|Inf|INF|nan|NaN|NAN)"
)


class _Representer(SafeRepresenter):
    """Plain data only, block mappings, flow lists of scalars, ambiguous strings quoted."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sort_base_mapping_type_on_output = False

    def ignore_aliases(self, data: Any) -> bool:
        return True

    def represent_plain_str(self, data: str) -> Any:
        quote = not isinstance(resolve_plain_scalar(data), str) or bool(
            _RE_YAML11_AMBIGUOUS.fullmatch(data)
        )
        style = "'" if quote else None
        if any(c in "\x85\u2028\u2029" for c in data):  # line breaks for the reader: escape
            style = '"'
        return self.represent_scalar(_TAG_STR, data, style=style)

    def represent_plain_float(self, data: float) -> Any:
        if math.isnan(data):
            text = ".nan"
        elif math.isinf(data):
            text = ".inf" if data > 0 else "-.inf"
        else:
            text = repr(data).lower()
            if "." not in text and "e" in text:  # 1e-06 -> 1.0e-06, also valid YAML 1.1
                text = text.replace("e", ".0e", 1)
        return self.represent_scalar(_TAG_FLOAT, text)

    def represent_plain_dict(self, data: dict[Any, Any]) -> Any:
        return self.represent_mapping(_TAG_MAP, data, flow_style=False)

    def represent_plain_list(self, data: list[Any]) -> Any:
        flat = all(v is None or isinstance(v, (bool, int, float)) for v in data)
        return self.represent_sequence(_TAG_SEQ, data, flow_style=bool(data) and flat)


_Representer.add_representer(str, _Representer.represent_plain_str)
_Representer.add_representer(float, _Representer.represent_plain_float)
_Representer.add_representer(dict, _Representer.represent_plain_dict)
_Representer.add_representer(list, _Representer.represent_plain_list)


def _to_plain(data: Any, sort_keys: bool, stack: tuple[int, ...] = ()) -> Any:
    if isinstance(data, Node):
        data = data.to_python()
    if dataclasses.is_dataclass(data) and not isinstance(data, type):
        data = {f.name: getattr(data, f.name) for f in dataclasses.fields(data)}
    if isinstance(data, (Mapping, list, tuple)) or hasattr(data, "tolist"):
        if id(data) in stack:
            raise ConfigError("cannot write recursive data as YAML")
        stack = (*stack, id(data))
    if isinstance(data, Mapping):
        items = [(_plain_scalar(k, "<dump>"), v) for k, v in data.items()]
        if sort_keys:
            items.sort(key=lambda kv: (type(kv[0]).__name__, str(kv[0])))
        return {k: _to_plain(v, sort_keys, stack) for k, v in items}
    if isinstance(data, (list, tuple)):
        return [_to_plain(v, sort_keys, stack) for v in data]
    tolist = getattr(data, "tolist", None)
    if callable(tolist) and getattr(data, "ndim", 0) > 0:  # numpy arrays
        return _to_plain(tolist(), sort_keys, stack)
    return _plain_scalar(data, "<dump>")


def dump_yaml(data: Any, *, sort_keys: bool = False) -> str:
    """Write plain data (or a :class:`Node`, dataclasses, numpy arrays) as YAML 1.2 text.

    Keys keep their insertion order (or are sorted with ``sort_keys=True``), mappings are
    written in block style, lists of numbers in flow style (``[0.1, 0.2]``). Strings that a
    YAML 1.1 or 1.2 reader could take for something else (``'off'``, ``'1e-6'``, ``'null'``)
    are quoted, floats keep a decimal point (``1.0e-06``), NaN and infinities are written
    ``.nan`` and ``.inf``. The output reads back with :func:`load_yaml` to equal data.
    """
    plain = _to_plain(data, sort_keys)
    yaml = YAML(typ="safe", pure=True)
    yaml.Representer = _Representer
    yaml.default_flow_style = False
    yaml.allow_unicode = True
    yaml.width = 4096
    yaml.indent(mapping=2, sequence=4, offset=2)
    stream = io.StringIO()
    yaml.dump(plain, stream)
    out = stream.getvalue()
    if not isinstance(plain, (dict, list)) and out.endswith("\n...\n"):
        out = out[: -len("...\n")]
    return out
