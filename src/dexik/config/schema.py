"""A tiny declarative schema: validate a :class:`~dexik.config.yamlio.Node` into plain data and
emit a JSON Schema (draft 2020-12) for editors.

Example::

    GAIN = Mapping(
        {
            "scale": Float(exclusive_min=0, description="K = scale * I"),
            "lower": Float(default=0.0),
            "upper": Float(default=1.0),
        },
        check=lambda g: None if g["lower"] <= g["upper"] else Invalid(
            "lower must be <= upper", at="lower"),
    )
    value = GAIN.validate(load_yaml("gain.yaml"))

Every schema accepts ``default=`` (used when the key is absent from its mapping; a
:class:`Mapping`'s default is itself validated, so ``default={}`` fills the defaults of its
fields), ``description=`` and ``title=`` (both go into the JSON Schema), ``nullable=`` (accept
``null`` as ``None``) and ``check=`` (a callable on the validated value for cross-field rules; it
may return ``None``/``True`` (fine), ``False`` or a message (failed), or raise :class:`Invalid`
or ``ValueError``; :class:`Invalid` may name the offending child with ``at=``).

Validation is strict: YAML 1.2 already reads ``1e-6`` as a float and ``off`` as the string
``'off'``, and no schema converts strings into numbers or booleans. The errors say so, with a
hint about the YAML 1.1 spelling that was probably meant. Errors are :class:`ValidationError`
(a :class:`~dexik.exceptions.ConfigError`) that carry the file, line, column, key path, the
value, what was expected and what is allowed::

    configs/x.yaml:12:7: tasks[2].gain.scale: expected a number > 0, got -3
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import logging
import math
import os
import re
from collections import abc
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Literal

import numpy as np

from dexik.config.yamlio import (
    KeyPart,
    Node,
    apply_overrides,
    describe_value,
    format_key_path,
    load_yaml,
)
from dexik.exceptions import ConfigError, DexikError

__all__ = [
    "JSON_SCHEMA_DIALECT",
    "MISSING",
    "Bool",
    "Dict",
    "Float",
    "Int",
    "Invalid",
    "List",
    "Mapping",
    "OneOf",
    "Raw",
    "Schema",
    "Str",
    "Tagged",
    "ValidationError",
    "Vector",
    "json_schema",
    "load_config",
]

logger = logging.getLogger(__name__)

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

Check = Callable[[Any], object]


class _Missing:
    """Marker for "no default"."""

    _instance: _Missing | None = None

    def __new__(cls) -> _Missing:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "MISSING"

    def __deepcopy__(self, memo: dict[int, Any]) -> _Missing:
        return self


MISSING: Any = _Missing()


class ValidationError(ConfigError):
    """A value does not match its schema.

    Besides the location of :class:`~dexik.exceptions.ConfigError` (``path``, ``line``,
    ``column``, ``key``) it carries ``value`` (the offending value as plain data), ``expected``
    (text), ``allowed`` (the allowed names, when there is a list) and ``hint``.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        column: int | None = None,
        key: str | None = None,
        value: Any = None,
        expected: str | None = None,
        allowed: Sequence[str] | None = None,
        hint: str | None = None,
    ) -> None:
        super().__init__(message, path=path, line=line, column=column, key=key)
        self.value = value
        self.expected = expected
        self.allowed = tuple(allowed) if allowed is not None else None
        self.hint = hint


class Invalid(ValueError):  # noqa: N818 - reads naturally in check functions: raise Invalid(...)
    """Raised (or returned) by a ``check=`` callable; ``at`` names the child to blame.

    ``at`` is a key, an index or a sequence of them, relative to the checked node, e.g.
    ``Invalid("lower must be <= upper", at="lower")`` or ``at=("bounds", 1)``.
    """

    def __init__(self, message: str, *, at: KeyPart | Sequence[KeyPart] | None = None) -> None:
        super().__init__(message)
        self.message = message
        if at is None:
            self.at: tuple[KeyPart, ...] = ()
        elif isinstance(at, (list, tuple)):
            self.at = tuple(at)
        else:
            self.at = (at,)


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

_YAML11_TRUE = {"yes", "on", "y"}
_YAML11_FALSE = {"no", "off", "n"}
_INF_NAN = {"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan"}
_RE_UNDERSCORE_NUMBER = re.compile(r"[-+]?[0-9][0-9_]*(\.[0-9_]*)?([eE][-+]?[0-9]+)?")
_RE_SEXAGESIMAL = re.compile(r"[-+]?[0-9]+(:[0-5]?[0-9])+(\.[0-9]*)?")
_RE_BINARY = re.compile(r"[-+]?0b[01_]+")
_RE_OLD_OCTAL = re.compile(r"[-+]?0[0-7_]+")


def _fmt(number: float) -> str:
    if isinstance(number, float) and number.is_integer() and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


def _python_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _string_hint(node: Node, target: Literal["number", "integer", "bool"]) -> str | None:
    """Explain why a string is not the number or boolean it probably was meant to be."""
    text = node.scalar
    if not isinstance(text, str):
        return None
    low = text.strip().lower()
    quoted = node.style is not None or node.tag is not None
    if low in _YAML11_TRUE | _YAML11_FALSE:
        if target == "bool":
            word = "true" if low in _YAML11_TRUE else "false"
            return (
                f"YAML 1.2 reads {text!r} as a string, not a boolean as YAML 1.1 did; write {word}"
            )
        return f"YAML 1.2 reads {text!r} as a string; YAML 1.1 read it as a boolean"
    if quoted and (low in {"true", "false"} or _python_number(text)):
        return "the value is quoted, so it is a string; remove the quotes"
    if target == "number" and low in _INF_NAN:
        return "write .inf, -.inf or .nan, the YAML 1.2 spellings"
    if _RE_UNDERSCORE_NUMBER.fullmatch(text) and "_" in text:
        return "YAML 1.2 has no '_' digit separators, YAML 1.1 had; write the digits only"
    if _RE_SEXAGESIMAL.fullmatch(text):
        return "YAML 1.1 read this as a base-60 number; YAML 1.2 reads a string"
    if _RE_BINARY.fullmatch(text):
        return "0b binary numbers are YAML 1.1; write a decimal or 0x hexadecimal number"
    if _python_number(text):
        return "YAML 1.2 does not read this spelling as a number"
    return None


def _did_you_mean(word: str, names: Sequence[str]) -> str | None:
    close = difflib.get_close_matches(word, list(names), n=3, cutoff=0.6)
    if not close:
        lowered = {n.lower(): n for n in names}
        if word.lower() in lowered:
            close = [lowered[word.lower()]]
    return ("did you mean " + " or ".join(repr(c) for c in close) + "?") if close else None


def _quote_list(names: Iterable[Any], limit: int = 30) -> str:
    names = list(names)
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (", ..." if len(names) > limit else "")


def _error(
    node: Node,
    message: str,
    *,
    key: KeyPart | None = None,
    expected: str | None = None,
    allowed: Sequence[str] | None = None,
    hint: str | None = None,
    value: Any = MISSING,
) -> ValidationError:
    """A :class:`ValidationError` at ``node`` (or at the key ``key`` of the mapping ``node``)."""
    if hint:
        message += f" ({hint})"
    if node.alias and key is None:
        message += f" [value of alias {node.alias}]"
    if key is not None and node.is_mapping and key in node:
        file, line, column = node.key_location(key)
        where = format_key_path((*node.parts, key))
    else:
        file, line, column, where = node.file, node.line, node.column, node.path
    return ValidationError(
        message,
        path=file,
        line=line,
        column=column,
        key=where or None,
        value=node.to_python() if value is MISSING else value,
        expected=expected,
        allowed=allowed,
        hint=hint,
    )


def _json_value(value: Any) -> tuple[bool, Any]:
    """Convert a default to JSON data; ``(False, None)`` if it cannot be represented."""
    if value is None or isinstance(value, (bool, int, str)):
        return True, value
    if isinstance(value, float):
        return (True, value) if math.isfinite(value) else (False, None)
    if isinstance(value, np.ndarray):
        return _json_value(value.tolist())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, abc.Mapping):
        out = {}
        for k, v in value.items():
            ok, converted = _json_value(v)
            if not ok or not isinstance(k, str):
                return False, None
            out[k] = converted
        return True, out
    if isinstance(value, (list, tuple)):
        items = []
        for v in value:
            ok, converted = _json_value(v)
            if not ok:
                return False, None
            items.append(converted)
        return True, items
    return False, None


# --------------------------------------------------------------------------------------------
# Base
# --------------------------------------------------------------------------------------------


class Schema:
    """Base class: common options and the validate / JSON Schema protocol.

    Subclasses implement :meth:`_convert` (node -> value, raising :class:`ValidationError`),
    :meth:`expected` (a short text: ``"a number > 0"``) and :meth:`_json` (the JSON Schema
    fragment without the common keywords).
    """

    kinds: frozenset[str] = frozenset({"mapping", "sequence", "scalar"})
    noun_plural = "items"

    def __init__(
        self,
        *,
        default: Any = MISSING,
        description: str | None = None,
        title: str | None = None,
        nullable: bool = False,
        check: Check | None = None,
    ) -> None:
        self.default = default
        self.description = description
        self.title = title
        self.nullable = nullable
        self.check = check

    # -- public --------------------------------------------------------------------------
    def validate(self, node: Node | Any) -> Any:
        """Validate a :class:`Node` (or plain data, wrapped with no line numbers)."""
        if not isinstance(node, Node):
            node = Node.from_data(node)
        if node.is_null and self.nullable:
            return None
        value = self._convert(node)
        if self.check is not None:
            self._run_check(node, value)
        return value

    @property
    def has_default(self) -> bool:
        return self.default is not MISSING

    def make_default(self) -> Any:
        """A fresh copy of the default (which must exist)."""
        return copy.deepcopy(self.default)

    def expected(self) -> str:
        return "a value"

    def to_json_schema(self) -> dict[str, Any]:
        """The JSON Schema fragment of this schema (no ``$schema`` keyword)."""
        fragment = self._json()
        if self.nullable:
            fragment = _nullable(fragment)
        if self.title:
            fragment["title"] = self.title
        if self.description:
            fragment["description"] = self.description
        if self.has_default:
            ok, value = _json_value(self.default)
            if ok:
                fragment["default"] = value
        return fragment

    # -- for subclasses ------------------------------------------------------------------
    def _convert(self, node: Node) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _json(self) -> dict[str, Any]:
        return {}

    def _wrong(
        self,
        node: Node,
        *,
        hint: str | None = None,
        allowed: Sequence[str] | None = None,
        extra: str = "",
    ) -> ValidationError:
        expected = self.expected()
        if self.nullable:
            expected += " or null"
        if hint is None and node.parts and node.is_null and node.text == "" and not node.style:
            hint = "the value is empty"
        return _error(
            node,
            f"expected {expected}, got {node.describe()}{extra}",
            expected=expected,
            allowed=allowed,
            hint=hint,
        )

    def _run_check(self, node: Node, value: Any) -> None:
        check = self.check
        if check is None:
            return
        name = getattr(check, "__name__", "check")
        try:
            outcome = check(value)
        except ConfigError:
            raise
        except Invalid as exc:
            raise _at(node, exc.at, exc.message) from None
        except (ValueError, DexikError) as exc:
            raise _error(node, str(exc)) from None
        if isinstance(outcome, Invalid):
            raise _at(node, outcome.at, outcome.message)
        if outcome is False:
            raise _error(node, f"failed the check {name}")
        if isinstance(outcome, str):
            raise _error(node, outcome)


def _at(node: Node, at: tuple[KeyPart, ...], message: str) -> ValidationError:
    """Locate a check failure at the child ``at`` of ``node`` (as far as it exists)."""
    target = node
    for i, part in enumerate(at):
        if target.is_mapping and part in target:
            if i == len(at) - 1:
                return _error(target, message, key=part)  # point at the key, not the value
            target = target[part]
        elif target.is_sequence and isinstance(part, int) and -len(target) <= part < len(target):
            target = target[part]
        else:
            break
    return _error(target, message)


def _nullable(fragment: dict[str, Any]) -> dict[str, Any]:
    kind = fragment.get("type")
    if isinstance(kind, str) and "const" not in fragment:
        fragment = dict(fragment)
        fragment["type"] = [kind, "null"]
        if "enum" in fragment:
            fragment["enum"] = [*fragment["enum"], None]
        return fragment
    return {"anyOf": [fragment, {"type": "null"}]}


# --------------------------------------------------------------------------------------------
# Scalars
# --------------------------------------------------------------------------------------------


class _Number(Schema):
    kinds = frozenset({"scalar"})
    word = "a number"

    def __init__(
        self,
        *,
        min: float | None = None,
        max: float | None = None,
        exclusive_min: float | None = None,
        exclusive_max: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self.min = min
        self.max = max
        self.exclusive_min = exclusive_min
        self.exclusive_max = exclusive_max

    def _bounds_text(self) -> str:
        parts = []
        if self.min is not None:
            parts.append(f">= {_fmt(self.min)}")
        if self.exclusive_min is not None:
            parts.append(f"> {_fmt(self.exclusive_min)}")
        if self.max is not None:
            parts.append(f"<= {_fmt(self.max)}")
        if self.exclusive_max is not None:
            parts.append(f"< {_fmt(self.exclusive_max)}")
        return " and ".join(parts)

    def expected(self) -> str:
        bounds = self._bounds_text()
        return f"{self.word} {bounds}" if bounds else self.word

    def _in_bounds(self, value: float) -> bool:
        # Written so that NaN fails every bound.
        if self.min is not None and not value >= self.min:
            return False
        if self.exclusive_min is not None and not value > self.exclusive_min:
            return False
        if self.max is not None and not value <= self.max:
            return False
        return not (self.exclusive_max is not None and not value < self.exclusive_max)

    def _json_bounds(self, fragment: dict[str, Any]) -> dict[str, Any]:
        if self.min is not None:
            fragment["minimum"] = self.min
        if self.exclusive_min is not None:
            fragment["exclusiveMinimum"] = self.exclusive_min
        if self.max is not None:
            fragment["maximum"] = self.max
        if self.exclusive_max is not None:
            fragment["exclusiveMaximum"] = self.exclusive_max
        return fragment


class Float(_Number):
    """A real number. Integers are accepted (``1`` -> ``1.0``); booleans and strings are not.

    ``min``/``max`` are inclusive bounds, ``exclusive_min``/``exclusive_max`` strict ones.
    With ``finite=True`` (default) ``.nan``, ``.inf`` and ``-.inf`` are rejected. With
    ``finite=False`` the infinities are accepted (open bounds, an infinite horizon) but ``.nan``
    still is not, unless ``allow_nan=True``: NaN is never a meaningful limit, and it would
    slip through ``lower <= upper`` checks. NaN never satisfies a bound.
    """

    noun_plural = "numbers"

    def __init__(self, *, finite: bool = True, allow_nan: bool = False, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.finite = finite
        self.allow_nan = allow_nan

    def _convert(self, node: Node) -> float:
        value = node.scalar if node.is_scalar else None
        if not node.is_scalar or isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = _string_hint(node, "number") if node.is_scalar else None
            if isinstance(value, bool):
                hint = "a boolean is not a number"
            raise self._wrong(node, hint=hint)
        try:
            number = float(value)
        except OverflowError:
            raise self._wrong(node, hint="too large for a float") from None
        if self.finite and not math.isfinite(number):
            raise _error(
                node,
                f"expected a finite number{self._suffix()}, got {describe_value(number)}",
                expected="a finite number" + self._suffix(),
                hint="NaN and infinities are not allowed here",
            )
        if math.isnan(number) and not self.allow_nan:
            raise _error(
                node,
                f"expected {self.expected()} (infinities allowed), got .nan",
                expected=self.expected(),
                hint="NaN is not allowed here; write .inf or -.inf for an open bound",
            )
        if not self._in_bounds(number):
            raise self._wrong(node)
        return number

    def _suffix(self) -> str:
        bounds = self._bounds_text()
        return f" {bounds}" if bounds else ""

    def _json(self) -> dict[str, Any]:
        return self._json_bounds({"type": "number"})


class Int(_Number):
    """An integer (no booleans, no floats such as ``3.0``, no strings)."""

    word = "an integer"
    noun_plural = "integers"

    def _convert(self, node: Node) -> int:
        value = node.scalar if node.is_scalar else None
        if not node.is_scalar or isinstance(value, bool) or not isinstance(value, int):
            hint = None
            if isinstance(value, bool):
                hint = "a boolean is not a number"
            elif isinstance(value, float) and math.isfinite(value) and value.is_integer():
                hint = f"write {int(value)} without a decimal point or exponent"
            elif node.is_scalar:
                hint = _string_hint(node, "integer")
            raise self._wrong(node, hint=hint)
        if not self._in_bounds(value):
            raise self._wrong(node)
        return value

    def _json(self) -> dict[str, Any]:
        return self._json_bounds({"type": "integer"})


class Bool(Schema):
    """``true`` or ``false`` only: ``yes``/``no``/``on``/``off`` are strings in YAML 1.2."""

    kinds = frozenset({"scalar"})
    noun_plural = "booleans"

    def expected(self) -> str:
        return "true or false"

    def _convert(self, node: Node) -> bool:
        value = node.scalar if node.is_scalar else None
        if not isinstance(value, bool):
            hint = _string_hint(node, "bool") if node.is_scalar else None
            if isinstance(value, int):
                hint = "numbers are not booleans"
            raise self._wrong(node, hint=hint)
        return value

    def _json(self) -> dict[str, Any]:
        return {"type": "boolean"}


class Str(Schema):
    """A string, optionally one of ``choices`` or matching ``pattern`` (full match).

    Numbers, booleans and null are not strings here; quote them (``'3'``) to pass a string.
    An unknown choice lists the allowed ones and suggests the closest (difflib).
    """

    kinds = frozenset({"scalar"})
    noun_plural = "strings"

    def __init__(
        self,
        *,
        choices: Iterable[str] | None = None,
        pattern: str | None = None,
        min_len: int = 0,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self.choices = tuple(choices) if choices is not None else None
        self.pattern = pattern
        self._regex = re.compile(pattern) if pattern is not None else None
        self.min_len = min_len

    def expected(self) -> str:
        if self.choices is not None:
            return "one of " + _quote_list(self.choices)
        text = "a string" if self.min_len <= 0 else "a non-empty string"
        if self.min_len > 1:
            text = f"a string of at least {self.min_len} characters"
        if self.pattern is not None:
            text += f" matching {self.pattern!r}"
        return text

    def _convert(self, node: Node) -> str:
        value = node.scalar if node.is_scalar else None
        if not isinstance(value, str):
            hint = None
            if node.is_scalar and value is not None:
                hint = f"quote it, as in '{node.text}', to pass a string"
            raise self._wrong(node, hint=hint, allowed=self.choices)
        if self.choices is not None and value not in self.choices:
            raise self._wrong(node, hint=_did_you_mean(value, self.choices), allowed=self.choices)
        if len(value) < self.min_len or (
            self._regex is not None and not self._regex.fullmatch(value)
        ):
            raise self._wrong(node)
        return value

    def _json(self) -> dict[str, Any]:
        fragment: dict[str, Any] = {"type": "string"}
        if self.choices is not None:
            fragment["enum"] = list(self.choices)
        if self.pattern is not None:
            fragment["pattern"] = f"^(?:{self.pattern})$"
        if self.min_len > 0:
            fragment["minLength"] = self.min_len
        return fragment


class Raw(Schema):
    """Anything: the value as plain data (``dict``/``list``/scalars)."""

    def _convert(self, node: Node) -> Any:
        return node.to_python()


# --------------------------------------------------------------------------------------------
# Collections
# --------------------------------------------------------------------------------------------


class List(Schema):
    """A list whose items all follow ``of``; returns a ``list``."""

    kinds = frozenset({"sequence"})

    def __init__(
        self,
        of: Schema | None = None,
        *,
        min_len: int = 0,
        max_len: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self.of = of if of is not None else Raw()
        self.min_len = min_len
        self.max_len = max_len

    def _count_text(self) -> str:
        if self.max_len is not None and self.max_len == self.min_len:
            return f"{self.min_len} "
        if self.max_len is not None and self.min_len > 0:
            return f"{self.min_len} to {self.max_len} "
        if self.max_len is not None:
            return f"at most {self.max_len} "
        if self.min_len > 0:
            return f"at least {self.min_len} "
        return ""

    def expected(self) -> str:
        return f"a list of {self._count_text()}{self.of.noun_plural}"

    def _check_length(self, node: Node) -> None:
        if not node.is_sequence:
            raise self._wrong(node)
        n = len(node)
        if n < self.min_len or (self.max_len is not None and n > self.max_len):
            raise self._wrong(node)

    def _convert(self, node: Node) -> Any:
        self._check_length(node)
        return [self.of.validate(item) for item in node]

    def _json(self) -> dict[str, Any]:
        fragment: dict[str, Any] = {"type": "array", "items": self.of.to_json_schema()}
        if self.min_len > 0:
            fragment["minItems"] = self.min_len
        if self.max_len is not None:
            fragment["maxItems"] = self.max_len
        return fragment


class Vector(List):
    """A fixed- or bounded-length list of numbers (``of=Float()`` by default).

    Returns a ``tuple`` of floats, or a float ``numpy.ndarray`` with ``as_array=True``.
    """

    def __init__(
        self,
        length: int | None = None,
        *,
        of: Schema | None = None,
        min_len: int | None = None,
        max_len: int | None = None,
        as_array: bool = False,
        **kwargs: Any,
    ) -> None:
        lo = length if length is not None else (min_len or 0)
        hi = length if length is not None else max_len
        super().__init__(of if of is not None else Float(), min_len=lo, max_len=hi, **kwargs)
        self.length = length
        self.as_array = as_array

    def _convert(self, node: Node) -> Any:
        items = super()._convert(node)
        if self.as_array:
            return np.asarray(items, dtype=float)
        return tuple(items)


class Mapping(Schema):
    """A mapping with known ``fields`` (name -> schema).

    * ``required``: the keys that must be present; by default every field without a default.
      Absent optional fields take their default, or are left out when they have none.
    * ``extra``: ``"forbid"`` (unknown keys are errors, with a did-you-mean), ``"allow"`` (kept
      as plain data) or ``"ignore"`` (dropped, logged).
    * ``into``: a callable (e.g. a dataclass) called with the validated fields as keywords; its
      ``TypeError``/``ValueError``/``DexikError`` become errors at the mapping.

    The output keeps the order of ``fields`` (then extra keys), so dumps are stable.
    """

    kinds = frozenset({"mapping"})
    noun_plural = "mappings"

    def __init__(
        self,
        fields: dict[str, Schema],
        *,
        required: Iterable[str] | None = None,
        extra: Literal["forbid", "allow", "ignore"] = "forbid",
        into: Callable[..., Any] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if extra not in ("forbid", "allow", "ignore"):
            raise ConfigError(f"schema: extra must be 'forbid', 'allow' or 'ignore', got {extra!r}")
        self.fields = dict(fields)
        if required is None:
            self.required = tuple(k for k, s in self.fields.items() if not s.has_default)
        else:
            self.required = tuple(required)
            unknown = [k for k in self.required if k not in self.fields]
            if unknown:
                raise ConfigError(f"schema: required keys {unknown} are not among the fields")
        self.extra = extra
        self.into = into

    def expected(self) -> str:
        if not self.fields:
            return "a mapping"
        return "a mapping with keys " + ", ".join(self.fields)

    def make_default(self) -> Any:
        """A :class:`Mapping`'s default is validated, so that ``{}`` fills the field defaults."""
        return self.validate(Node.from_data(copy.deepcopy(self.default), filename="<default>"))

    def _convert(self, node: Node) -> Any:
        return self._convert_mapping(node)

    def _convert_checked(
        self,
        node: Node,
        discriminator: tuple[str, str],
        siblings: dict[str, Mapping] | None = None,
    ) -> Any:
        """Validate ``node`` as a variant of a :class:`Tagged`: fields, ``into`` and ``check``.

        ``siblings`` (the other variants) let an unknown key name the variant it belongs to.
        """
        if node.is_null and self.nullable:
            return None
        value = self._convert_mapping(node, discriminator, siblings)
        if self.check is not None:
            self._run_check(node, value)
        return value

    def _convert_mapping(
        self,
        node: Node,
        discriminator: tuple[str, str] | None = None,
        siblings: dict[str, Mapping] | None = None,
    ) -> Any:
        if not node.is_mapping:
            raise self._wrong(node)
        known = set(self.fields)
        if discriminator is not None:
            known.add(discriminator[0])
        extras: dict[Any, Any] = {}
        for key in node:
            if not isinstance(key, str):
                raise _error(
                    node,
                    f"keys must be strings, got the key {describe_value(key)}",
                    key=key,
                    expected="a string key",
                    value=key,
                )
            if key in known:
                continue
            if self.extra == "forbid":
                allowed = sorted(known)
                hint = _misplaced_key_hint(key, self, discriminator, siblings)
                hint = hint or _did_you_mean(key, allowed)
                message = f"unknown key {key!r}"
                if hint:
                    message += f"; {hint}"
                message += f" (allowed keys: {', '.join(allowed)})" if allowed else ""
                raise _error(
                    node,
                    message,
                    key=key,
                    expected="one of the keys " + ", ".join(allowed),
                    allowed=allowed,
                    value=key,
                )
            if self.extra == "allow":
                extras[key] = node[key].to_python()
            else:
                logger.info("ignoring unknown key %r at %s", key, node.location())
        values: dict[str, Any] = {}
        if discriminator is not None and discriminator[0] not in self.fields and self.into is None:
            values[discriminator[0]] = discriminator[1]
        for name, schema in self.fields.items():
            if name in node:
                values[name] = schema.validate(node[name])
            elif name in self.required:
                required = ", ".join(self.required)
                raise _error(
                    node,
                    f"missing required key {name!r} (required keys: {required})",
                    expected=f"a mapping with the key {name!r}",
                    allowed=list(self.fields),
                )
            elif schema.has_default:
                values[name] = schema.make_default()
        values.update(extras)
        if self.into is None:
            return values
        try:
            return self.into(**values)
        except (TypeError, ValueError, DexikError) as exc:
            if isinstance(exc, ConfigError) and exc.path is not None:
                raise
            name = getattr(self.into, "__name__", "value")
            raise _error(node, f"invalid {name}: {exc}") from None

    def _json(self) -> dict[str, Any]:
        fragment: dict[str, Any] = {
            "type": "object",
            "properties": {k: s.to_json_schema() for k, s in self.fields.items()},
        }
        if self.required:
            fragment["required"] = list(self.required)
        if self.extra == "forbid":
            fragment["additionalProperties"] = False
        return fragment


class Dict(Schema):
    """A mapping with free keys (strings, optionally constrained by ``keys=Str(...)``) whose
    values all follow ``of``; returns a ``dict`` in file order."""

    kinds = frozenset({"mapping"})
    noun_plural = "mappings"

    def __init__(
        self, of: Schema | None = None, *, keys: Str | None = None, min_len: int = 0, **kwargs: Any
    ) -> None:
        super().__init__(**kwargs)
        self.of = of if of is not None else Raw()
        self.keys = keys if keys is not None else Str()
        self.min_len = min_len

    def expected(self) -> str:
        more = f"at least {self.min_len} " if self.min_len > 0 else ""
        return f"a mapping of {more}names to {self.of.noun_plural}"

    def _convert(self, node: Node) -> dict[str, Any]:
        if not node.is_mapping or len(node) < self.min_len:
            raise self._wrong(node)
        out: dict[str, Any] = {}
        for key in node:
            try:
                name = self.keys.validate(key)
            except ValidationError as exc:
                raise _error(node, f"bad key: {exc.reason}", key=key, value=key) from None
            out[name] = self.of.validate(node[key])
        return out

    def _json(self) -> dict[str, Any]:
        fragment: dict[str, Any] = {
            "type": "object",
            "additionalProperties": self.of.to_json_schema(),
        }
        key_schema = self.keys.to_json_schema()
        key_schema.pop("type", None)
        if key_schema:
            fragment["propertyNames"] = key_schema
        if self.min_len > 0:
            fragment["minProperties"] = self.min_len
        return fragment


def _child_mappings(schema: Schema, path: str, depth: int) -> Iterable[tuple[str, Mapping]]:
    """The mappings that ``schema`` holds (through lists, dicts, unions), with their paths."""
    if depth < 0:
        return
    if isinstance(schema, Mapping):
        yield path, schema
        for name, field_schema in schema.fields.items():
            yield from _child_mappings(field_schema, f"{path}.{name}" if path else name, depth - 1)
    elif isinstance(schema, Tagged):
        for tag, variant in schema.variants.items():
            yield from _child_mappings(variant, f"{path} ({schema.key}: {tag})", depth)
    elif isinstance(schema, OneOf):
        for alternative in schema.alternatives:
            yield from _child_mappings(alternative, path, depth)
    elif isinstance(schema, (List, Dict)):
        yield from _child_mappings(schema.of, f"{path}[...]", depth)


def _misplaced_key_hint(
    key: str,
    mapping: Mapping,
    discriminator: tuple[str, str] | None,
    siblings: dict[str, Mapping] | None,
) -> str | None:
    """Explain an unknown ``key`` that is a valid key elsewhere.

    A key of another variant of the same tagged union (``backend`` under ``method: clik``) or
    a key of a mapping nested one or two levels below (``integrator`` written at the top level
    instead of under ``simulation``: an indentation slip).
    """
    if discriminator is not None and siblings:
        owners = [tag for tag, variant in siblings.items() if key in variant.fields]
        if owners:
            tags = " or ".join(f"{discriminator[0]}: {tag}" for tag in owners)
            return f"{key!r} belongs to {tags}, not to {discriminator[0]}: {discriminator[1]}"
    owners = []
    for name, field_schema in mapping.fields.items():
        for path, child in _child_mappings(field_schema, name, 1):
            if key in child.fields and path not in owners:
                owners.append(path)
    if owners:
        shown = " or ".join(repr(o) for o in owners[:3])
        return f"{key!r} is a key of {shown}: is it indented wrongly?"
    return None


# --------------------------------------------------------------------------------------------
# Unions
# --------------------------------------------------------------------------------------------


class OneOf(Schema):
    """The first of ``alternatives`` that validates (JSON Schema ``anyOf``).

    When only one alternative accepts the kind of the node (mapping, list or single value), its
    own, more precise, error is reported.
    """

    def __init__(self, *alternatives: Schema, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if not alternatives:
            raise ConfigError("schema: OneOf needs at least one alternative")
        self.alternatives = alternatives
        self.kinds = frozenset().union(*(a.kinds for a in alternatives))

    def expected(self) -> str:
        return "one of: " + "; ".join(a.expected() for a in self.alternatives)

    def _convert(self, node: Node) -> Any:
        errors: list[ValidationError] = []
        for alternative in self.alternatives:
            try:
                return alternative.validate(node)
            except ValidationError as exc:
                errors.append(exc)
        matching = [i for i, a in enumerate(self.alternatives) if node.kind in a.kinds]
        if len(matching) == 1:
            raise errors[matching[0]]
        raise self._wrong(node)

    def _json(self) -> dict[str, Any]:
        return {"anyOf": [a.to_json_schema() for a in self.alternatives]}


class Tagged(Schema):
    """A tagged union of mappings, chosen by the value of the discriminator ``key``.

    ``Tagged("law", {"constant": Mapping({...}), "threshold": Mapping({...})})`` reads
    ``{law: threshold, ...}`` with the ``threshold`` schema. The discriminator is added to each
    variant's keys; in a dict output it comes first (unless the variant defines it as a field,
    or builds an object with ``into=``, in which case it is not passed on). With ``default_tag``
    the key may be omitted.
    """

    kinds = frozenset({"mapping"})
    noun_plural = "mappings"

    def __init__(
        self,
        key: str,
        variants: dict[str, Mapping],
        *,
        default_tag: str | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if not variants:
            raise ConfigError("schema: Tagged needs at least one variant")
        if default_tag is not None and default_tag not in variants:
            raise ConfigError(f"schema: default_tag {default_tag!r} is not a variant")
        self.key = key
        self.variants = dict(variants)
        self.default_tag = default_tag
        self._tag_schema = Str(choices=list(self.variants))

    def expected(self) -> str:
        return f"a mapping with {self.key}: one of {_quote_list(self.variants)}"

    def _convert(self, node: Node) -> Any:
        if not node.is_mapping:
            raise self._wrong(node)
        if self.key in node:
            tag = self._tag_schema.validate(node[self.key])
        elif self.default_tag is not None:
            tag = self.default_tag
        else:
            allowed = list(self.variants)
            raise _error(
                node,
                f"missing required key {self.key!r} (one of {_quote_list(allowed)})",
                expected=f"a mapping with the key {self.key!r}",
                allowed=allowed,
            )
        return self.variants[tag]._convert_checked(node, (self.key, tag), self.variants)

    def _json(self) -> dict[str, Any]:
        tags = list(self.variants)
        fragment: dict[str, Any] = {
            "type": "object",
            "properties": {self.key: {"enum": tags}},
        }
        if self.default_tag is None:
            fragment["required"] = [self.key]
        branches = []
        for tag, variant in self.variants.items():
            then = variant.to_json_schema()
            then["properties"] = {self.key: {"const": tag}, **then.get("properties", {})}
            condition: dict[str, Any] = {
                "properties": {self.key: {"const": tag}},
                "required": [self.key],
            }
            branches.append({"if": condition, "then": then})
            if tag == self.default_tag:
                branches.append({"if": {"not": {"required": [self.key]}}, "then": then})
        fragment["allOf"] = branches
        return fragment


# --------------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------------


def json_schema(
    schema: Schema, *, title: str | None = None, schema_id: str | None = None
) -> dict[str, Any]:
    """A complete JSON Schema document (draft 2020-12) for editors (e.g. yaml-language-server).

    ``check=`` rules and "finite" constraints cannot be expressed and are left out.
    """
    document: dict[str, Any] = {"$schema": JSON_SCHEMA_DIALECT}
    if schema_id is not None:
        document["$id"] = schema_id
    if title is not None:
        document["title"] = title
    document.update(schema.to_json_schema())
    return document


def load_config(
    source: str | bytes | os.PathLike[str] | Node,
    schema: Schema,
    *,
    overrides: Iterable[str] = (),
    filename: str | None = None,
) -> Any:
    """Load a YAML file (or text), apply ``--set`` overrides, and validate it with ``schema``.

    Overrides may add keys that the file leaves out (``allow_new=True``): the schema then
    rejects misspelt ones, naming ``--set KEY=VALUE`` as their origin.
    """
    node = source if isinstance(source, Node) else load_yaml(source, filename=filename)
    overrides = list(overrides)
    if overrides:
        node = apply_overrides(node, overrides, allow_new=True)
    return schema.validate(node)
