"""Validation of a loaded configuration against its pydantic models, with located errors.

The models (:mod:`dexik.config.spec`) are pydantic v2 models whose single values are the leaves
of this module: :class:`Number` (also arithmetic text with ``pi``), :class:`Text`,
:class:`Flag`, :class:`Raw`. Leaves are strict (YAML 1.2 reads ``1e-6`` as a float and ``off``
as the string ``'off'``; no string becomes a number or a boolean) and fail with an
:class:`Invalid` that says what was expected. :class:`Seq`, :class:`NameMap`, :class:`AnyOf`
and :class:`Tagged` are pydantic's ``list``, ``dict`` and discriminated unions of leaves or models
(pydantic validates the items and locates their errors), with the words for their own shape. Each
leaf is a wrap validator around its pydantic type and lets ``null`` through itself when it is
nullable (no union with ``None`` to build). :func:`load_config` maps
pydantic's error back to the YAML node it names and raises a :class:`ValidationError` (a
:class:`~dexik.exceptions.ConfigError`) with the file, line, column, key path and a hint (the
YAML 1.1 spelling that was probably meant, a did-you-mean, a unit)::

    configs/x.yaml:12:7: tasks[2].gain.scale: expected a number > 0, got -3
"""

from __future__ import annotations

import functools
import math
import os
import re
from collections.abc import Callable, Iterable, Sequence
from typing import Annotated, Any, Literal, Union

import pydantic
from annotated_types import Len
from pydantic import AfterValidator, Discriminator, Field, Tag
from pydantic_core import core_schema

from dexik.config.expr import ExpressionError, evaluate, number_hint
from dexik.config.yamlio import (
    KeyPart,
    Node,
    apply_overrides,
    describe_raw,
    did_you_mean,
    load_yaml,
    resolve_includes,
)
from dexik.exceptions import ConfigError

__all__ = ["Invalid", "ValidationError", "load_config"]


class ValidationError(ConfigError):
    """A value does not match its model: besides the location of
    :class:`~dexik.exceptions.ConfigError` it carries ``value`` (plain data), ``expected``
    (text), ``allowed`` (the allowed names, when there is a list) and ``hint``."""

    def __init__(
        self,
        message: str,
        *,
        value: Any = None,
        expected: str | None = None,
        allowed: Sequence[str] | None = None,
        hint: str | None = None,
        **where: Any,
    ) -> None:
        super().__init__(message, **where)
        self.value, self.expected, self.hint = value, expected, hint
        self.allowed = tuple(allowed) if allowed is not None else None


class Invalid(ValueError):  # noqa: N818 - reads naturally in checks: raise Invalid(...)
    """A value (or a cross-field rule) failed. ``at`` names the child to blame, relative to the
    checked value (its last key is reported at the key); ``hint_for`` asks for the hint about a
    string that was meant as a ``"number"`` or a ``"bool"`` (it needs the YAML node)."""

    def __init__(
        self,
        message: str,
        *,
        at: KeyPart | Sequence[KeyPart] | None = None,
        hint: str | None = None,
        hint_for: str | None = None,
        detail: str = "",
        expected: str | None = None,
        allowed: Sequence[str] | None = None,
        empty: bool = False,
    ) -> None:
        super().__init__(message)
        self.message, self.hint, self.hint_for, self.detail = message, hint, hint_for, detail
        self.at = () if at is None else tuple(at) if isinstance(at, (list, tuple)) else (at,)
        self.expected, self.allowed, self.empty = expected, allowed, empty


# -- Hints -----------------------------------------------------------------------------------------

_YAML11_TRUE, _YAML11_FALSE = {"yes", "on", "y"}, {"no", "off", "n"}
_INF_NAN = {"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan"}
_RE_UNDERSCORE_NUMBER = re.compile(r"[-+]?[0-9][0-9_]*(\.[0-9_]*)?([eE][-+]?[0-9]+)?")
_RE_SEXAGESIMAL = re.compile(r"[-+]?[0-9]+(:[0-5]?[0-9])+(\.[0-9]*)?")
_RE_BINARY = re.compile(r"[-+]?0b[01_]+")


def _python_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def string_hint(node: Node, target: str) -> str | None:
    """Why a string is not the ``"number"`` or ``"bool"`` it probably was meant to be."""
    text = node.scalar if node.is_scalar else None
    if not isinstance(text, str):
        return None
    low = text.strip().lower()
    if low in _YAML11_TRUE | _YAML11_FALSE:
        if target == "bool":
            word = "true" if low in _YAML11_TRUE else "false"
            return (
                f"YAML 1.2 reads {text!r} as a string, not a boolean as YAML 1.1 did; write {word}"
            )
        return f"YAML 1.2 reads {text!r} as a string; YAML 1.1 read it as a boolean"
    quoted = node.style is not None or node.tag is not None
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


def quote_list(names: Iterable[Any], limit: int = 30) -> str:
    names = list(names)
    return ", ".join(repr(n) for n in names[:limit]) + (", ..." if len(names) > limit else "")


def _fmt(number: float) -> str:
    if isinstance(number, float) and number.is_integer() and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


# -- Leaves ----------------------------------------------------------------------------------------


class Leaf:
    """A single value of the configuration. ``native()`` is its pydantic type: the constraints
    pydantic checks (strict: no string becomes a number) and its JSON Schema; ``prepare``
    reads what pydantic cannot (arithmetic text) and ``refuse`` puts pydantic's error in dexik's
    words, an :class:`Invalid`. ``leaf.type`` is the annotation of a model field, ``leaf(value)``
    the value checked, ``expected()`` what it accepts (messages, the YAML reference)."""

    kinds: frozenset[str] = frozenset({"scalar"})
    noun = "items"

    def __init__(self, *, nullable: bool = False) -> None:
        self.nullable = nullable

    def native(self) -> Any:
        return Any

    def expected(self) -> str:
        return "a value"

    def prepare(self, value: Any) -> Any:
        return value

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        return self.wrong(value)

    def _validate(self, value: Any, handler: Any) -> Any:
        if value is None and self.nullable:
            return None
        prepared = self.prepare(value)
        try:
            return handler(prepared)
        except pydantic.ValidationError as exc:
            raise self.refuse(value, prepared, exc.errors()[0]["type"]) from None

    @property
    def type(self) -> Any:
        """The pydantic annotation: the native type, validated through this leaf."""
        return Annotated[self.native(), self]

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        # the wrap validator as a core schema: pydantic need not inspect its signature
        return core_schema.no_info_wrap_validator_function(self._validate, handler(source))

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        return out

    def __get_pydantic_json_schema__(self, core_schema: Any, handler: Any) -> dict[str, Any]:
        """The native type's schema, or null (``_validate`` lets null through, not pydantic)."""
        out = self._json(handler(core_schema))
        if not self.nullable:
            return out
        if "anyOf" in out and not isinstance(self, Container):
            return {"anyOf": [*out["anyOf"], {"type": "null"}]}
        return {"anyOf": [out, {"type": "null"}]}

    @functools.cached_property
    def _adapter(self) -> pydantic.TypeAdapter[Any]:
        return pydantic.TypeAdapter(self.type)

    def __call__(self, value: Any) -> Any:
        try:
            return self._adapter.validate_python(value, strict=True)
        except pydantic.ValidationError as exc:
            raise exc.errors()[0]["ctx"]["error"] from None

    def wrong(self, value: Any, **kwargs: Any) -> Invalid:
        expected = self.expected() + (" or null" if self.nullable else "")
        message = f"expected {expected}, got {describe_raw(value)}"
        return Invalid(message, expected=expected, empty=True, **kwargs)


class Number(Leaf):
    """A real number (integers too, never booleans) or arithmetic text (``pi/2 - 0.1``).

    ``min``/``max`` are inclusive, ``exclusive_min`` strict. ``finite`` (default) refuses
    ``.nan`` and the infinities; with ``finite=False`` infinities are accepted (open bounds) but
    NaN never is (it would slip through ``lower <= upper``)."""

    noun = "numbers"

    def __init__(
        self,
        *,
        min: float | None = None,
        max: float | None = None,
        exclusive_min: float | None = None,
        finite: bool = True,
        nullable: bool = False,
    ) -> None:
        super().__init__(nullable=nullable)
        self.min, self.max, self.exclusive_min, self.finite = min, max, exclusive_min, finite

    def _bounds(self) -> str:
        parts = [f">= {_fmt(self.min)}"] if self.min is not None else []
        parts += [f"> {_fmt(self.exclusive_min)}"] if self.exclusive_min is not None else []
        parts += [f"<= {_fmt(self.max)}"] if self.max is not None else []
        return " and ".join(parts)

    def expected(self) -> str:
        return f"a number {self._bounds()}".rstrip()

    def native(self) -> Any:
        """A float: ``prepare`` has evaluated the text (the JSON Schema also accepts text)."""
        bounds = Field(
            ge=self.min, gt=self.exclusive_min, le=self.max, allow_inf_nan=not self.finite
        )
        return Annotated[float, bounds]

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        return {"anyOf": [out, {"title": "arithmetic with pi, e.g. 'pi/2'", "type": "string"}]}

    def prepare(self, value: Any) -> Any:
        x = value
        if isinstance(value, str):
            expected = f"{self.expected()} or an arithmetic expression such as 'pi/2 - 0.1'"
            try:
                x = evaluate(value)
            except ExpressionError as exc:
                message = f"expected {expected}, got {value!r}"
                raise Invalid(
                    message, expected=expected, hint_for="text", detail=f": {exc}"
                ) from None
        if not self.finite and isinstance(x, float) and math.isnan(x):
            raise Invalid(
                f"expected {self.expected()} (infinities allowed), got {self._got(value, x)}",
                expected=self.expected(),
                hint="NaN is not allowed here; write .inf or -.inf for an open bound",
            )
        return x

    @staticmethod
    def _got(value: Any, x: Any) -> str:
        return f"{value!r} = {x:g}" if isinstance(value, str) else describe_raw(value)

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        got, text = self._got(value, prepared), isinstance(value, str)
        if error == "finite_number":
            expected = f"a finite number {self._bounds()}".rstrip()
            nan = "NaN and " if not text or math.isnan(prepared) else ""
            hint = f"{nan}infinities are not allowed here"
            return Invalid(f"expected {expected}, got {got}", expected=expected, hint=hint)
        if error in ("float_type", "float_parsing"):
            why = {bool: "a boolean is not a number", int: "too large for a float"}
            return self.wrong(value, hint=why.get(type(value)))
        return Invalid(f"expected {self.expected()}, got {got}") if text else self.wrong(value)


class Text(Leaf):
    """A string, optionally one of ``choices`` (an unknown one gets a did-you-mean); numbers,
    booleans and null are not strings here."""

    noun = "strings"

    def __init__(
        self, *, choices: Iterable[str] | None = None, min_len: int = 0, nullable: bool = False
    ) -> None:
        super().__init__(nullable=nullable)
        self.choices = tuple(choices) if choices is not None else None
        self.min_len = min_len

    def expected(self) -> str:
        if self.choices is not None:
            return "one of " + quote_list(self.choices)
        return "a non-empty string" if self.min_len > 0 else "a string"

    def native(self) -> Any:
        if self.choices is not None:
            return Literal[self.choices]
        return Annotated[str, Field(min_length=self.min_len)] if self.min_len else str

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        if not isinstance(value, str):
            scalar = not isinstance(value, (dict, list)) and value is not None
            hint = f"quote it, as in '{describe_raw(value)}', to pass a string" if scalar else None
            return self.wrong(value, hint=hint, allowed=self.choices)
        if self.choices is not None:
            return self.wrong(value, hint=did_you_mean(value, self.choices), allowed=self.choices)
        return self.wrong(value)


class Flag(Leaf):
    """``true`` or ``false`` only: ``yes``/``no``/``on``/``off`` are strings in YAML 1.2."""

    noun = "booleans"

    def expected(self) -> str:
        return "true or false"

    def native(self) -> Any:
        return bool

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        if isinstance(value, str):
            return self.wrong(value, hint_for="bool")
        return self.wrong(
            value, hint="numbers are not booleans" if isinstance(value, int) else None
        )


class Raw(Leaf):
    """Anything: the value as plain data."""

    kinds = frozenset({"mapping", "sequence", "scalar"})


# -- Containers: pydantic's list, dict and discriminated union, with dexik's words for their shape -


def _kind(value: Any) -> str:
    if isinstance(value, (dict, pydantic.BaseModel)):
        return "mapping"
    return "sequence" if isinstance(value, list) else "scalar"


def _about(of: Any, what: str) -> Any:
    """``kinds``, ``noun`` or ``expected`` of a leaf, a model or a union of models (whose
    metadata holds a marker with ``expected()``)."""
    if isinstance(of, Leaf):
        return getattr(of, what)() if what == "expected" else getattr(of, what)
    if what != "expected":
        return frozenset({"mapping"}) if what == "kinds" else "mappings"
    markers = [m for m in getattr(of, "__metadata__", ()) if hasattr(m, "expected")]
    return (markers[0] if markers else of).expected()


def _annotation(of: Any) -> Any:
    return of.type if isinstance(of, Leaf) else of


class Container(Leaf):
    """A value that pydantic validates from its parts (``native``, whose errors keep their
    place); ``prepare`` checks its shape before the parts. ``of``: a leaf, a model or a union of
    models."""

    def _validate(self, value: Any, handler: Any) -> Any:
        return None if value is None and self.nullable else handler(self.prepare(value))

    @property
    def type(self) -> Any:
        return Annotated[self.native(), self]


class Seq(Container):
    """A list of ``of`` (``length``, or ``min_len`` to ``max_len`` items); ``check(items)``
    may raise :class:`Invalid` for a rule over the whole list."""

    kinds = frozenset({"sequence"})

    def __init__(
        self,
        of: Any,
        length: int | None = None,
        *,
        min_len: int = 0,
        max_len: int | None = None,
        check: Callable[[list[Any]], None] | None = None,
        nullable: bool = False,
    ) -> None:
        super().__init__(nullable=nullable)
        self.of, self.rule = of, check
        self.min_len = length if length is not None else min_len
        self.max_len = length if length is not None else max_len

    def expected(self) -> str:
        lo, hi = self.min_len, self.max_len
        if hi is None:
            count = f"at least {lo} " if lo > 0 else ""
        else:
            count = f"{lo} " if hi == lo else f"{lo} to {hi} " if lo > 0 else f"at most {hi} "
        return f"a list of {count}{_about(self.of, 'noun')}"

    def prepare(self, value: Any) -> Any:
        top = self.max_len if self.max_len is not None else math.inf
        if not isinstance(value, list) or not self.min_len <= len(value) <= top:
            raise self.wrong(value)
        return value

    def native(self) -> Any:
        items = Annotated[list[_annotation(self.of)], Len(self.min_len, self.max_len)]  # type: ignore[valid-type,misc]
        return items if self.rule is None else Annotated[items, AfterValidator(self._rule)]

    def _rule(self, items: list[Any]) -> list[Any]:
        if self.rule is not None:
            self.rule(items)
        return items


class NameMap(Container):
    """``{name: of}`` in file order (at least ``min_len`` entries)."""

    kinds = frozenset({"mapping"})
    noun = "mappings"

    def __init__(self, of: Any, *, min_len: int = 0, nullable: bool = False) -> None:
        super().__init__(nullable=nullable)
        self.of, self.min_len = of, min_len

    def expected(self) -> str:
        more = f"at least {self.min_len} " if self.min_len > 0 else ""
        return f"a mapping of {more}names to {_about(self.of, 'noun')}"

    def prepare(self, value: Any) -> Any:
        if not isinstance(value, dict) or len(value) < self.min_len:
            raise self.wrong(value)
        for key in value:
            if not isinstance(key, str):
                raise Invalid(f"bad key: expected a string, got {describe_raw(key)}", at=key)
        return value

    def native(self) -> Any:
        return Annotated[dict[str, _annotation(self.of)], Len(self.min_len)]  # type: ignore[misc]


class AnyOf(Container):
    """The first of ``alternatives`` (leaves, models, unions of models) that accepts the value:
    a single value is tried on the single-value leaves in turn, a mapping or a list goes to the
    alternative of its kind. When only one alternative is of the value's kind, its own (more
    precise) error is reported."""

    def __init__(self, *alternatives: Any, nullable: bool = False) -> None:
        super().__init__(nullable=nullable)
        self.alternatives = alternatives
        self.kinds = frozenset().union(*(_about(a, "kinds") for a in alternatives))

    def expected(self) -> str:
        return "one of: " + "; ".join(_about(a, "expected") for a in self.alternatives)

    def _pick(self, value: Any) -> str | None:
        kind = _kind(value)
        matching = [i for i, a in enumerate(self.alternatives) if kind in _about(a, "kinds")]
        for i in matching:
            alternative = self.alternatives[i]
            if isinstance(alternative, Container) or not isinstance(alternative, Leaf):
                return str(i)
            try:
                alternative(value)
            except Invalid:
                continue
            return str(i)
        return str(matching[0]) if len(matching) == 1 else None

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        if "oneOf" in out:  # the alternatives may overlap (arithmetic text, 'auto')
            out["anyOf"] = out.pop("oneOf")
        return out

    def native(self) -> Any:
        members = [Annotated[_annotation(a), Tag(str(i))] for i, a in enumerate(self.alternatives)]
        expected = self.expected() + (" or null" if self.nullable else "")
        pick = Discriminator(
            self._pick, custom_error_type="dexik_either", custom_error_message=expected
        )
        return Annotated[Union[tuple(members)], pick]  # noqa: UP007 - a runtime union


class Tagged(Container):
    """The discriminated union of ``variants`` (models) by ``key`` (``default``: the variant when
    the key is absent)."""

    kinds = frozenset({"mapping"})
    noun = "mappings"

    def __init__(self, key: str, variants: dict[str, Any], default: str | None = None) -> None:
        super().__init__()
        self.key, self.variants, self.default = key, variants, default
        for tag, variant in variants.items():
            variant.union = (key, tag, variants)

    def expected(self) -> str:
        return f"a mapping with {self.key}: one of {quote_list(self.variants)}"

    def prepare(self, value: Any) -> Any:
        if isinstance(value, pydantic.BaseModel):  # a variant already
            return value
        if not isinstance(value, dict):
            raise self.wrong(value)
        tags = list(self.variants)
        if self.key not in value and self.default is None:
            message = f"missing required key {self.key!r} (one of {quote_list(tags)})"
            raise Invalid(message, expected=f"a mapping with the key {self.key!r}", allowed=tags)
        if self.key in value:
            try:
                Text(choices=tags)(value[self.key])
            except Invalid as exc:
                exc.at = (self.key, None)  # at the value, not at the key
                raise
        return value

    def _pick(self, value: Any) -> str:
        if isinstance(value, pydantic.BaseModel):
            return f"{self.key}={getattr(value, self.key)}"
        return f"{self.key}={value.get(self.key, self.default)}"

    def native(self) -> Any:
        members = tuple(Annotated[v, Tag(f"{self.key}={t}")] for t, v in self.variants.items())
        return Annotated[Union[members], Discriminator(self._pick)]  # noqa: UP007 - runtime


# -- Errors: from pydantic's location to the YAML node ---------------------------------------------


def _descend(node: Node, loc: Iterable[Any]) -> Node:
    """The node that ``loc`` names; parts that are not in the document (union tags) are
    skipped."""
    for part in loc:
        if (node.is_mapping and part in node) or (
            node.is_sequence and isinstance(part, int) and -len(node) <= part < len(node)
        ):
            node = node[part]
    return node


def _located(node: Node, error: Invalid) -> ValidationError:
    node, key = _descend(node, error.at[:-1]), None
    if error.at and node.is_mapping and error.at[-1] in node:
        key = error.at[-1]  # point at the key, not at its value
    else:
        node = _descend(node, error.at[-1:])
    hint = error.hint
    if hint is None and error.hint_for is not None:
        text = node.scalar if node.is_scalar else None
        if error.hint_for == "text" and isinstance(text, str):
            hint = string_hint(node, "number") or number_hint(text)
        else:
            hint = string_hint(node, error.hint_for)
    message = error.message + ("" if hint else error.detail)
    if hint is None and error.empty and node.parts and node.is_null and node.text == "":
        hint = "the value is empty"
    if hint:
        message += f" ({hint})"
    if node.alias and key is None:
        message += f" [value of alias {node.alias}]"
    value = key if key is not None else node.to_python()
    return ValidationError(
        message,
        value=value,
        expected=error.expected,
        allowed=error.allowed,
        hint=hint,
        **node.where(key),
    )


def _from_pydantic(root: Node, error: Any) -> ValidationError:
    node = _descend(root, error["loc"])
    ctx = error.get("ctx") or {}
    kind = error["type"]
    if isinstance(ctx.get("error"), Invalid):
        return _located(node, ctx["error"])
    if kind == "dexik_either":
        message = f"expected {error['msg']}, got {node.describe()}"
        return _located(node, Invalid(message, expected=error["msg"], empty=True))
    return _located(node, Invalid(str(error["msg"])))  # pragma: no cover - every leaf is ours


def read_config(
    source: str | bytes | os.PathLike[str] | Node,
    overrides: Iterable[str] = (),
    *,
    filename: str | None = None,
) -> Node:
    """The document of ``source`` with its ``include`` read in and ``overrides`` applied (they may
    add keys the file leaves out: the model then refuses misspelt ones, naming ``--set``)."""
    node = source if isinstance(source, Node) else load_yaml(source, filename=filename)
    overrides = list(overrides)
    node = resolve_includes(node)
    return apply_overrides(node, overrides, allow_new=True) if overrides else node


def load_config(
    source: str | bytes | os.PathLike[str] | Node,
    model: type[pydantic.BaseModel],
    *,
    overrides: Iterable[str] = (),
    filename: str | None = None,
) -> dict[str, Any]:
    """Load a YAML file (or text, or a :class:`Node`), apply ``--set`` overrides and validate it
    with ``model``: plain data with every default filled in (see :func:`read_config`)."""
    node = read_config(source, overrides, filename=filename)
    try:
        validated = model.model_validate(node.to_python())
    except pydantic.ValidationError as exc:
        raise _from_pydantic(node, exc.errors(include_url=False)[0]) from None
    data: dict[str, Any] = validated.model_dump(by_alias=True, warnings=False)
    return data
