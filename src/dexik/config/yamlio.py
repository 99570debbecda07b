"""Safe YAML 1.2 loading on ruamel.yaml: exact locations, limits, includes, ``--set`` overrides
and dumping.

ruamel.yaml composes one document into its representation graph (nodes with tag, style and a
start mark: file, line, column); nothing is constructed, and :class:`Node` is a read-only located
view of it. While reading, dexik's composer refuses every tag but the YAML 1.2 core ones, duplicate
keys, undefined and recursive aliases, more than ``max_nodes`` nodes *after* alias expansion,
nesting deeper than ``max_depth`` and ``%YAML 1.1``; files over ``max_bytes`` are refused unread.
Plain scalars follow the YAML 1.2 core schema (``1e-6`` is a float; ``yes``, ``off``, ``0:44``,
``1_000`` are strings); the merge key ``<<`` is supported.
"""

from __future__ import annotations

import copy
import difflib
import io
import math
import os
import re
from collections.abc import Hashable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.composer import Composer
from ruamel.yaml.constructor import SafeConstructor
from ruamel.yaml.error import MarkedYAMLError, StreamMark, YAMLError
from ruamel.yaml.events import AliasEvent, MappingStartEvent, SequenceStartEvent
from ruamel.yaml.nodes import MappingNode, ScalarNode, SequenceNode
from ruamel.yaml.reader import ReaderError
from ruamel.yaml.representer import SafeRepresenter
from ruamel.yaml.resolver import VersionedResolver
from ruamel.yaml.tag import Tag

from dexik.exceptions import ConfigError

MAX_BYTES = 2 * 1024 * 1024  # default limit on the size of a YAML file or text (2 MiB)
MAX_NODES = 200_000  # default limit on the number of nodes after alias expansion
MAX_DEPTH = 100  # default limit on the nesting depth of collections (after alias expansion)
INCLUDE = "include"  # the top-level key that reads another file's top-level keys in at its place

KeyPart = Hashable  # a mapping key (usually str) or a sequence index (int)

_CORE = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT, _BOOL, _NULL, _MAP, _SEQ, _MERGE = (
    _CORE + name for name in ("str", "int", "float", "bool", "null", "map", "seq", "merge")
)
_CORE_SCHEMA = {  # the YAML 1.2 core schema (YAML 1.2.2, section 10.3.2), in resolution order
    "null": r"~|null|Null|NULL|",
    "bool": r"true|True|TRUE|false|False|FALSE",
    "int": r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+",
    "float": r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
    "merge": r"<<",
}
_RE_CORE = {_CORE + name: re.compile(f"(?:{rx})\\Z") for name, rx in _CORE_SCHEMA.items()}
_NOT_STR_IN_YAML11 = re.compile(  # booleans, '=', number-like: sexagesimal, dates, versions, ...
    r"(?:y|Y|yes|Yes|YES|n|N|no|No|NO|on|On|ON|off|Off|OFF|=|[-+.]?[0-9].*"
    r"|[-+]?\.(inf|Inf|INF|nan|NaN|NAN))\Z"
)


class _Resolver(VersionedResolver):
    """Plain scalars by the core schema only (ruamel's YAML 1.2 resolver also reads ``1_000``,
    ``0b101`` and dates as non-strings)."""

    processing_version = (1, 2)  # for the scanner, without looking for a %YAML directive

    def resolve(self, kind: Any, value: Any, implicit: Any) -> Any:
        if kind is not ScalarNode or not implicit[0]:
            return super().resolve(kind, value, implicit)
        return Tag(suffix=next((tag for tag, rx in _RE_CORE.items() if rx.match(value)), _STR))


def _construct(node: ScalarNode) -> Any:
    """The value of a scalar node from its core tag (resolved, or explicit and checked)."""
    tag, text = str(node.tag), node.value
    if tag == _INT:
        return int(text, 8 if text[:2] == "0o" else 16 if text[:2] == "0x" else 10)
    if tag == _FLOAT:
        return math.nan if "nan" in text.lower() else float(text.lower().replace(".inf", "inf"))
    return {_NULL: None, _BOOL: text.lower() == "true"}.get(tag, text)


def _plain(data: Any, _stack: tuple[int, ...] = ()) -> Any:
    """Plain data of mappings, lists and tuples (shared values copied, recursive data refused)."""
    if isinstance(data, (Mapping, list, tuple)):
        if id(data) in _stack:
            raise ConfigError("recursive data cannot be used as a configuration", path="<dump>")
        _stack = (*_stack, id(data))
        if not isinstance(data, Mapping):
            return [_plain(v, _stack) for v in data]
        return {_plain(k): _plain(v, _stack) for k, v in data.items()}
    kind = next((t for t in (bool, int, float, str) if isinstance(data, t)), None)
    if data is not None and kind is None:
        message = f"cannot use a value of type {type(data).__name__} in a configuration (expected"
        raise ConfigError(f"{message} null, bool, int, float, str, list or mapping)", path="<dump>")
    return data if kind is None else kind(data)  # IntEnum, str subclasses, ... as plain types


def format_key_path(parts: Iterable[KeyPart]) -> str:
    """Format key parts as ``tasks[2].gain.scale`` (odd keys as ``["a.b"]``)."""
    out = ""
    for part in parts:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        elif isinstance(part, str) and re.fullmatch(r"[A-Za-z_$][A-Za-z0-9_$\-]*", part):
            out += f".{part}" if out else part
        else:
            text = part if isinstance(part, str) else repr(part)
            out += '["' + text.replace("\\", "\\\\").replace('"', '\\"') + '"]'
    return out


_PATH_TOKEN = re.compile(  # a key (first, or after a '.'), [index], ["double"] or ['single'] quoted
    r"""(?:^|(?<=.)\.)(?P<key>[^.\[\]=\s"']+)|\[\s*(?:(?P<index>-?[0-9]+)"""
    r"""|"(?P<dq>(?:[^"\\]|\\.)*)"|'(?P<sq>[^']*)')\s*\]"""
)
_PATH_VALUE: dict[str, Any] = {"index": int, "dq": lambda text: re.sub(r"\\(.)", r"\1", text)}
_PATH_HELP = "expected keys separated by '.', indices as [N], odd keys as [\"...\"]"


def parse_key_path(text: str, *, origin: str | None = None) -> tuple[KeyPart, ...]:
    """Parse ``tasks[2].gain.scale`` (or ``a["x.y"]``) into ``("tasks", 2, "gain", "scale")``."""
    parts: list[KeyPart] = []
    text, pos = text.strip(), 0
    while pos < len(text) or not parts:  # at least one part
        match = _PATH_TOKEN.match(text, pos)
        if match is None:
            message = f"malformed key path {text!r} at character {pos + 1} ({_PATH_HELP})"
            raise ConfigError(message, path=origin)
        kind, pos = str(match.lastgroup), match.end()
        parts.append(_PATH_VALUE.get(kind, str)(match[kind]))
    return tuple(parts)


def describe_raw(value: Any) -> str:
    """How a loaded value is shown after "got" in messages: ``a mapping``, ``-3``, ``'off'``."""
    if isinstance(value, Mapping):
        return "a mapping" if value else "an empty mapping {}"
    if isinstance(value, list):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else ".inf" if value > 0 else "-.inf"
    return repr(value[:57] + "..." if isinstance(value, str) and len(value) > 60 else value)


def did_you_mean(word: str, names: Sequence[str]) -> str | None:
    """``"did you mean 'dt'?"`` for the names closest to ``word`` (or equal but for case)."""
    close = difflib.get_close_matches(word, list(names), n=3, cutoff=0.6)
    if not close:
        close = [n for n in names if n.lower() == word.lower()][:1]
    return ("did you mean " + " or ".join(repr(c) for c in close) + "?") if close else None


def _stamp(node: Any, mark: Any) -> Any:
    """``node`` with itself and everything under it located at ``mark``."""
    node.start_mark = mark
    pairs = node.value if isinstance(node, MappingNode) else ()
    for child in node.value if isinstance(node, SequenceNode) else [c for p in pairs for c in p]:
        _stamp(child, mark)
    return node


def _at(mark: Any) -> tuple[str, int | None, int | None]:
    """``(file, line, column)`` of a start mark, 1-based."""
    return mark.name, *((None, None) if mark.line is None else (mark.line + 1, mark.column + 1))


def _short_tag(tag: str) -> str:
    """``tag:yaml.org,2002:python/object`` -> ``!!python/object``."""
    return "!!" + tag[len(_CORE) :] if tag.startswith(_CORE) else tag


@dataclass(frozen=True, repr=False)
class Node:
    """A read-only view of one value of a loaded document: ``file`` (``--set KEY=VALUE`` for an
    overridden value), ``line`` and ``column`` (1-based, ``None`` without source text), ``parts``
    (the key path) and ``path`` (``tasks[2].gain``). Mappings support ``node["key"]``, ``in``,
    ``len``, iteration over their keys and ``items()``; sequences ``node[i]``, ``len`` and
    iteration; scalars ``.scalar``."""

    _value: Any  # a ruamel.yaml ScalarNode, SequenceNode or MappingNode
    parts: tuple[KeyPart, ...] = ()
    file: str = field(init=False)
    line: int | None = field(init=False)
    column: int | None = field(init=False)
    is_mapping: bool = field(init=False)
    is_sequence: bool = field(init=False)
    is_scalar: bool = field(init=False)
    is_null: bool = field(init=False)
    style: str | None = field(init=False)  # of a scalar: None (plain), ', ", |, >
    tag: str | None = field(init=False)  # of a scalar, as written if explicit (short: !!str)
    text: str | None = field(init=False)  # of a scalar, as written ("" for an empty value)

    def __post_init__(self) -> None:  # the init=False fields, in order (set once: it is frozen)
        value, scalar = self._value, isinstance(self._value, ScalarNode)
        explicit = scalar and getattr(value.ctag, "handle", None) is not None
        kinds = (isinstance(value, MappingNode), isinstance(value, SequenceNode), scalar)
        tag = _short_tag(value.tag) if explicit else None
        of_scalar = (value.tag == _NULL, value.style, tag, value.value) if scalar else _NO_SCALAR
        vars(self).update(zip(_DERIVED, (*_at(value.start_mark), *kinds, *of_scalar), strict=True))

    @property
    def path(self) -> str:
        return format_key_path(self.parts)

    @property
    def alias(self) -> str | None:
        """``"*name (anchored at line L, column C)"`` if this value was written as an alias."""
        target = self._value.anchor  # an alias's node holds the anchored node (see _Composer)
        if target is None or isinstance(target, str) or self.line is None:
            return None
        _, line, column = _at(target.start_mark)
        return f"*{target.anchor} (anchored at line {line}, column {column})"

    def location(self) -> str:
        """``file:line:column`` (as much as is known)."""
        return self.file + ("" if self.line is None else f":{self.line}:{self.column}")

    def error(self, message: str, *, key: KeyPart | None = None) -> ConfigError:
        """A :class:`ConfigError` located at this node (or at the key ``key`` of a mapping)."""
        return ConfigError(message, **self.where(key))

    def where(self, key: KeyPart | None = None) -> dict[str, Any]:
        """This node's location (or its key ``key``'s) as :class:`ConfigError`'s keywords."""
        (file, line, column), parts = (self.file, self.line, self.column), self.parts
        if key is not None and key in self:
            (file, line, column), parts = self.key_location(key), (*parts, key)
        return {"path": file, "line": line, "column": column, "key": format_key_path(parts) or None}

    def key_location(self, key: KeyPart) -> tuple[str, int | None, int | None]:
        """``(file, line, column)`` of the key ``key`` of this mapping."""
        return _at(self._entries()[key][0].start_mark)

    @property
    def scalar(self) -> Any:
        """The value of a scalar node (``None``, bool, int, float or str)."""
        if not self.is_scalar:
            raise self.error(f"expected a single value, got {self.describe()}")
        return _construct(self._value)

    def _entries(self) -> dict[Any, tuple[ScalarNode, Any]]:
        """``(key node, value node)`` by key (merges are flattened: the mapping's own keys win)."""
        if not self.is_mapping:
            raise self.error(f"expected a mapping, got {self.describe()}")
        return {_construct(key): (key, value) for key, value in self._value.value}

    def __getitem__(self, key: KeyPart) -> Node:
        if self.is_sequence and isinstance(key, int) and not isinstance(key, bool):
            n = len(self._value.value)
            if not -n <= key < n:
                raise self.error(f"index {key} out of range for a list of {n} items")
            return Node(self._value.value[key], (*self.parts, key % n))
        entries = self._entries()
        if key not in entries:
            names = [str(k) for k in entries]
            close = did_you_mean(str(key), names)
            shown = ", ".join(names[:20]) + (", ..." if len(names) > 20 else "")
            valid = f" (valid keys: {shown})" if names else " (the mapping is empty)"
            raise self.error(f"missing key {key!r}{f'; {close}' if close else ''}{valid}")
        return Node(entries[key][1], (*self.parts, key))

    def __contains__(self, key: object) -> bool:
        return self.is_mapping and key in self._entries()

    def __len__(self) -> int:
        if self.is_scalar:
            raise self.error(f"expected a mapping or a list, got {self.describe()}")
        return len(self._entries() if self.is_mapping else self._value.value)

    def __iter__(self) -> Iterator[Any]:
        """Keys of a mapping, item nodes of a sequence (a scalar: an error, from ``len``)."""
        return iter(self._entries()) if self.is_mapping else map(self.__getitem__, range(len(self)))

    def items(self) -> list[tuple[Any, Node]]:
        return [(k, Node(v, (*self.parts, k))) for k, (_, v) in self._entries().items()]

    def to_python(self) -> Any:
        """Plain data: ``dict`` / ``list`` / scalars; aliases become independent copies."""
        if self.is_mapping:
            return {key: value.to_python() for key, value in self.items()}
        return [item.to_python() for item in self] if self.is_sequence else self.scalar

    def describe(self) -> str:
        """A short description of the value, for messages: ``a mapping``, ``-3``, ``'off'``."""
        return describe_raw(self._value.value if self.is_sequence else self.to_python())

    def __repr__(self) -> str:
        return f"Node({type(self._value).__name__} at {self.location()} {self.path})"


_DERIVED = [f.name for f in fields(Node) if not f.init]  # set by Node.__post_init__, in order
_NO_SCALAR = (False, None, None, None)  # is_null, style, tag and text of a collection
_MERGER = SafeConstructor()  # for its flatten_mapping: '<<' pairs replaced by theirs
_ALLOWED = "allowed tags: !!str, !!int, !!float, !!bool, !!null, !!map, !!seq"


class _Composer(Composer):
    """ruamel's composer with dexik's guards; errors name the key path being read. An alias gets a
    node of its own, located where it is written, that holds the anchored node as its ``anchor``."""

    def __init__(self, loader: Any = None) -> None:
        super().__init__(loader)
        self.max_nodes, self.max_depth = loader.dexik_limits
        self.frames: list[list[Any]] = []  # per open collection: [is a sequence, key or index]
        self.sizes: dict[int, tuple[int, int]] = {}  # id(node) -> (nodes, depth) after expansion
        self.count = 0

    def path(self, extra: tuple[KeyPart, ...] = (), *, syntax: bool = False) -> str | None:
        """The key path being read (for a syntax error: to the item of the innermost collection)."""
        parts: list[KeyPart] = []
        for i, (is_sequence, key) in enumerate(self.frames):
            if not is_sequence and (key is None or (syntax and i == len(self.frames) - 1)):
                break
            parts.append(key)
        text = format_key_path((*parts, *extra))
        if len(text) > 120:  # keep both ends, cut between parts: a.b[0][0]...[0][0]
            cuts = [match.start() for match in re.finditer(r"[.\[]", text)]
            head = max([1, *(i for i in cuts if i < 50)])
            tail = min((i for i in cuts if i >= len(text) - 50), default=len(text) - 50)
            text = text[:head] + "..." + text[tail:]
        return text or None

    def fail(self, message: str, mark: Any, extra: tuple[KeyPart, ...] = ()) -> ConfigError:
        file, line, column = _at(mark)
        return ConfigError(message, path=file, line=line, column=column, key=self.path(extra))

    def compose_document(self) -> Any:
        event = self.parser.peek_event()
        if event.version and tuple(event.version) != (1, 2):
            version = ".".join(map(str, event.version))
            message = f"unsupported %YAML {version} directive: dexik reads YAML 1.2 only"
            raise self.fail(f"{message} (remove the directive)", event.start_mark)
        return super().compose_document()

    def compose_node(self, parent: Any, index: Any) -> Any:
        if isinstance(index, (MappingNode, SequenceNode)):
            message = f"mapping keys must be single values, got {Node(index).describe()} as a key"
            raise self.fail(message, index.start_mark)
        if parent is not None:  # the key or item being read in the enclosing collection
            self.frames[-1][1] = _construct(index) if isinstance(index, ScalarNode) else index
        event = self.parser.peek_event()
        node = self._alias(event) if isinstance(event, AliasEvent) else self._compose(event)
        if parent is not None:
            self.frames[-1][1] = index + 1 if isinstance(parent, SequenceNode) else None
        return node

    def _compose(self, event: Any) -> Any:
        kind = {SequenceStartEvent: "sequence", MappingStartEvent: "mapping"}.get(type(event))
        self._check_tag(event, kind or "scalar")
        self._count(1, event.start_mark)
        if kind and len(self.frames) >= self.max_depth:
            message = f"collections nested deeper than the limit of {self.max_depth} levels"
            raise self.fail(message, event.start_mark)
        self.frames.append([kind == "sequence", 0])  # a scalar's frame is never read
        node = super().compose_node(None, None)  # ruamel's path resolvers (unused) need no index
        self.frames.pop()
        children = [v for _, v in node.value] if kind == "mapping" else node.value if kind else []
        sizes = [self.sizes[id(c)] for c in children]
        depth = 1 + max((d for _, d in sizes), default=0) if kind else 0
        self.sizes[id(node)] = (1 + sum(n for n, _ in sizes), depth)
        if event.tag == "!" and not kind:  # the non-specific tag: a string (YAML 1.2, 6.9.1)
            node.ctag = Tag(suffix=_STR)
        if kind == "mapping":
            self._check_mapping(node)
        return node

    def _check_mapping(self, node: MappingNode) -> None:
        seen: dict[Any, Any] = {}
        for key, value in node.value:
            name, mark = _construct(key), key.start_mark
            merged = value.value if isinstance(value, SequenceNode) else [value]
            if key.tag == _MERGE and not all(isinstance(v, MappingNode) for v in merged):
                message = "the merge key '<<' needs a mapping or a list of mappings"
                raise self.fail(message, value.start_mark, (name,))
            if name in seen and key.tag != _MERGE:
                (_, line, column), (_, again, at) = _at(seen[name]), _at(mark)
                message = f"duplicate key {describe_raw(name)}: first defined at line {line}, "
                message += f"column {column}, again at line {again}, column {at}"
                raise self.fail(message, mark, (name,))
            seen[name] = mark
            if isinstance(value, ScalarNode) and value.value == "" and value.style is None:
                value.start_mark = key.end_mark  # an empty value: at the ':', not lines below
        _MERGER.flatten_mapping(node)

    def _count(self, n: int, mark: Any, what: str = "") -> None:
        self.count += n
        if self.count > self.max_nodes:
            message = f"the document has more than {self.max_nodes} nodes after alias expansion"
            raise self.fail(f"{message}{what} (alias bomb?); simplify it or raise max_nodes", mark)

    def _alias(self, event: Any) -> Any:
        name, mark = self.parser.get_event().anchor, event.start_mark
        target = self.anchors.get(name)
        if target is None:
            raise self.fail(f"undefined alias *{name} (no anchor &{name} before it)", mark)
        if target.end_mark is None:  # a collection still being read
            message = f"recursive alias *{name}: it refers to a collection that contains it"
            raise self.fail(message, mark)
        size, depth = self.sizes[id(target)]
        self._count(size, mark, f" (alias *{name} expands to {size} nodes)")
        if len(self.frames) + depth > self.max_depth:
            message = f"alias *{name} nests collections deeper than the limit of {self.max_depth}"
            raise self.fail(message, mark)
        use = copy.copy(target)
        use.start_mark, use.anchor = mark, target
        self.sizes[id(use)] = (size, depth)
        return use

    def _check_tag(self, event: Any, kind: str) -> None:
        tag, short = event.tag, _short_tag(event.tag or "")
        if tag in (None, "!", {"sequence": _SEQ, "mapping": _MAP}.get(kind)):
            return
        if kind == "scalar" and tag in (_STR, _INT, _FLOAT, _BOOL, _NULL):
            if tag == _STR or _RE_CORE[tag].match(event.value):  # the float pattern takes "3" too
                return
            what = {_BOOL: "true or false", _NULL: "null or ~"}.get(tag)
            message = f"{event.value!r} is not a YAML 1.2 {short[2:]} (expected {what})"
            invalid = f"{event.value!r} is not a valid {short} value"
            raise self.fail(message if what else invalid, event.start_mark)
        why = f"not a YAML 1.2 core tag for a {kind}" if tag.startswith(_CORE) else "unknown tag"
        if short.startswith("!!python"):
            why = "python tags are never constructed (safe loading)"
        raise self.fail(f"tag {short} is not allowed: {why}; {_ALLOWED}", event.start_mark)


_SYNTAX_HINTS = {
    "'\\t'": " (YAML does not allow tabs for indentation: indent with spaces)",
    "mapping values are not allowed": " (a key indented deeper than the keys above it, or a "
    "': ' inside a plain value: fix the indentation or quote the value)",
}


def load_yaml(
    path_or_text: str | bytes | os.PathLike[str],
    *,
    filename: str | None = None,
    max_bytes: int = MAX_BYTES,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> Node:
    """One YAML 1.2 document (an empty one is null) from a path (``os.PathLike``, or a one-line
    ``str`` ending in ``.yaml``/``.yml`` or naming a file), YAML text or UTF-8 ``bytes``; errors
    are :class:`~dexik.exceptions.ConfigError` s naming ``filename`` (default: the path)."""
    source, path = path_or_text, None
    if isinstance(source, os.PathLike) or (
        isinstance(source, str)
        and "\n" not in source
        and (source.endswith((".yaml", ".yml")) or os.path.isfile(source))
    ):
        path = str(os.fspath(source))
    name = filename or path or "<string>"
    if path is not None:
        try:
            with open(path, "rb") as handle:
                data = handle.read(max_bytes + 1)  # no further than the limit
        except OSError as exc:
            raise ConfigError(f"cannot read the file: {exc.strerror or exc}", path=name) from exc
    elif isinstance(source, (str, bytes, bytearray)):
        data = source.encode("utf-8", "surrogatepass") if isinstance(source, str) else bytes(source)
    else:
        message = f"expected a path, YAML text or bytes, got {type(source).__name__}"
        raise ConfigError(message, path=name)
    if len(data) > max_bytes:
        size = f"file is {os.path.getsize(path)} bytes," if path else "text is"
        raise ConfigError(f"{size} larger than the limit of {max_bytes} bytes", path=name)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        message = f"not valid UTF-8 (byte 0x{data[exc.start]:02x})"  # of the file or the text
        before = data[: exc.start].decode("utf-8-sig", errors="replace").split("\n")
        raise ConfigError(message, path=name, line=len(before), column=len(before[-1]) + 1) from exc
    yaml = YAML(typ="safe", pure=True)
    yaml.Resolver, yaml.Composer = _Resolver, _Composer
    yaml.dexik_limits = (max_nodes, max_depth)  # type: ignore[attr-defined]
    stream = io.StringIO(text)
    stream.name = name  # the file every start mark names
    try:
        root = yaml.compose(stream)
    except YAMLError as exc:
        if not (isinstance(exc, MarkedYAMLError) and exc.problem_mark is not None):
            # ruamel's own first line, e.g. "unacceptable character #x0007: special characters..."
            before = text[: exc.position].split("\n") if isinstance(exc, ReaderError) else []
            line, column = (len(before), len(before[-1]) + 1) if before else (None, None)
            reason = "YAML syntax error: " + (str(exc).strip().splitlines() or [repr(exc)])[0]
            raise ConfigError(reason, path=name, line=line, column=column) from None
        reason, key = str(exc.problem), yaml.composer.path(syntax=True)
        if reason == "but found another document":  # ruamel's composer reads one document
            reason = "expected a single YAML document, found a second one "
            reason, key = reason + "(remove the '---' separator or split the file)", None
        else:
            reason += "".join(hint for cue, hint in _SYNTAX_HINTS.items() if cue in reason)
            at = exc.context_mark
            where = f" started at line {at.line + 1}, column {at.column + 1}" if at else ""
            reason += f" ({exc.context}{where})" if exc.context else ""
            reason = "YAML syntax error: " + reason.replace("\n", " ")
        _, line, column = _at(exc.problem_mark)
        raise ConfigError(reason, path=name, line=line, column=column, key=key) from None
    return Node(ScalarNode(_NULL, "", StreamMark(name, 0, 0, 0)) if root is None else root)


def resolve_includes(node: Node, *, _chain: tuple[Path, ...] = ()) -> Node:
    """The document with its top-level ``include: FILE`` (relative to this file) replaced by
    FILE's top-level keys, each value located in its own file; a key given twice, a cycle, a
    missing file or a FILE that is not a mapping are errors located at the ``include`` key."""
    if not (node.is_mapping and INCLUDE in node) or node.parts:
        return node
    value, source = node[INCLUDE], Path(node.file)
    if not (value.is_scalar and isinstance(value.scalar, str) and value.scalar.strip()):
        raise value.error(f"expected a file name (relative to this file), got {value.describe()}")
    path = (source.parent if source.is_file() else Path()) / Path(value.scalar).expanduser()
    chain = _chain or (source.resolve(),)
    if path.resolve() in chain:
        names = " -> ".join(str(p) for p in (*chain, path))
        raise node.error(f"include cycle: {names}", key=INCLUDE)
    try:
        included = resolve_includes(load_yaml(path), _chain=(*chain, path.resolve()))
    except ConfigError as exc:
        if exc.line is not None:  # an error inside the included file: located there
            raise
        raise node.error(f"cannot include {str(path)!r}: {exc.reason}", key=INCLUDE) from exc
    if not included.is_mapping:
        message = f"the included file {str(path)!r} must be a mapping of top-level keys"
        raise node.error(f"{message}, got {included.describe()}", key=INCLUDE)
    for inner in included:
        if inner in node:
            file, line, column = included.key_location(inner)
            message = f"key {inner!r} is also read from {file}:{line}:{column} by 'include'"
            raise node.error(f"{message}; give it in one place", key=inner)
    merged = copy.copy(node._value)
    merged.value = []
    for key, pair in node._entries().items():
        merged.value += included._entries().values() if key == INCLUDE else [pair]
    return Node(merged)


def _set_path(node: Node, parts: tuple[KeyPart, ...], new: Any, mark: Any, allow_new: bool) -> Any:
    """The graph node of ``node`` with ``parts`` (relative to it) replaced by ``new``: new keys are
    located at ``mark``; a missing key or index is an error at ``mark.name`` (the override)."""
    if not parts:
        return new
    part, out = parts[0], copy.copy(node._value)
    if allow_new and node.is_mapping and isinstance(part, str) and part not in node:
        empty = Node(MappingNode(_MAP, [], mark), (*node.parts, part))  # for the rest of the path
        new = _set_path(empty, parts[1:], new, mark, allow_new)
        out.value = [*out.value, (ScalarNode(_STR, part, mark), new)]
        return out
    try:
        child = node[part]
    except ConfigError as exc:  # e.g. "x.yaml:2:3: simulation: missing key 'dtt'; did you ..."
        into_list = node.is_sequence and isinstance(part, str)
        hint = f"; use an index such as {format_key_path((*node.parts, 0))}" if into_list else ""
        raise ConfigError(f"{exc}{hint}", path=mark.name) from None
    new = _set_path(child, parts[1:], new, mark, allow_new)
    if node.is_sequence:
        out.value = [*out.value]
        out.value[part] = new
    else:
        pairs = node._entries()
        pairs[part] = (pairs[part][0], new)
        out.value = list(pairs.values())
    return out


def apply_overrides(root: Node, overrides: Iterable[str], *, allow_new: bool = False) -> Node:
    """The document with ``--set KEY=VALUE`` overrides: ``KEY`` a key path (``a[1].b``,
    ``a["odd.key"]``), ``VALUE`` one YAML scalar or flow collection that replaces the subtree,
    located at ``--set KEY=VALUE``. Unknown keys and indices are errors naming the valid ones
    (``allow_new`` creates missing keys)."""
    for item in [overrides] if isinstance(overrides, str) else overrides:
        origin = f"--set {item}"
        key_text, sep, value_text = item.partition("=")
        if not sep:
            message = "expected KEY=VALUE (e.g. simulation.dt=0.01), found no '='"
            raise ConfigError(message, path=origin)
        parts = parse_key_path(key_text, origin=origin)
        try:
            value = load_yaml(value_text.encode("utf-8", "surrogatepass"), filename=origin)
        except ConfigError as exc:
            where = f" at character {exc.column} of the value" if exc.column is not None else ""
            raise ConfigError(f"{exc.reason}{where}", path=origin) from None
        if not value.is_scalar and value_text.lstrip()[:1] not in ("[", "{"):
            message = f"the value {value_text.strip()!r} must be a single YAML value or a flow "
            message += "collection ([a, b] or {k: v}); quote it to pass a string"
            raise ConfigError(message, path=origin)
        mark = StreamMark(origin, 0, None, None)  # type: ignore[arg-type]  # no line: not a file
        root = Node(_set_path(root, parts, _stamp(value._value, mark), mark, allow_new), root.parts)
    return root


class _Representer(SafeRepresenter):
    """Plain data only (from :func:`_plain`: no shared values, so no anchors), keys in order,
    block mappings (lists are flow lists if all their items are plain scalars)."""

    def represent_plain_str(self, data: str) -> Any:  # quoted if a YAML 1.1 reader misreads it
        style = "'" if _NOT_STR_IN_YAML11.match(data) else None
        line_break = re.search("[\x85\u2028\u2029]", data)  # escaped, for the reader
        return self.represent_scalar(_STR, data, style='"' if line_break else style)

    def represent_plain_float(self, data: float) -> Any:
        node = self.represent_float(data)
        if "." not in node.value and "e" in node.value:  # 1e-06 -> 1.0e-06, also YAML 1.1
            node.value = node.value.replace("e", ".0e", 1)
        return node


_Representer.add_representer(str, _Representer.represent_plain_str)
_Representer.add_representer(float, _Representer.represent_plain_float)
_Representer.add_representer(dict, lambda r, d: r.represent_mapping(_MAP, d, flow_style=False))


def dump_yaml(data: Any, *, sort_keys: bool = False) -> str:
    """Plain data (or a :class:`Node`) as YAML text that a YAML 1.2 or 1.1 reader reads back to
    equal data: keys in order (or sorted), block mappings, flow lists of scalars, ambiguous strings
    quoted (``'off'``, ``'1e-6'``), floats with a decimal point (``1.0e-06``, ``.nan``)."""
    plain = _plain(data.to_python() if isinstance(data, Node) else data)
    yaml = YAML(typ="safe", pure=True)
    yaml.Representer, yaml.Resolver = _Representer, _Resolver
    yaml.representer.sort_base_mapping_type_on_output = sort_keys
    yaml.default_flow_style, yaml.allow_unicode, yaml.width = None, True, 4096
    yaml.indent(mapping=2, sequence=4, offset=2)
    stream = io.StringIO()
    yaml.dump(plain, stream)
    out, scalar = stream.getvalue(), not isinstance(plain, (dict, list))
    return out[: -len("...\n")] if scalar and out.endswith("\n...\n") else out  # the end marker
