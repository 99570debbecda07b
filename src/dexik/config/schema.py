"""Validation of a configuration against its pydantic models, with located errors.

The models' fields (:mod:`dexik.config.spec`) are annotated with the values of this module, each
its pydantic type (strict: YAML 1.2 reads ``1e-6`` as a float, ``off`` as a string; no string
becomes a number or a boolean) inside a validator that says what was expected. :func:`load_config`
maps the error back to its YAML node: a :class:`ValidationError` with the file, line, column,
key path and a hint (a YAML 1.1 spelling, a did-you-mean, a unit)::

    configs/x.yaml:12:7: tasks[2].gain.scale: expected a number > 0, got -3
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import KW_ONLY, InitVar, dataclass, field
from typing import Annotated, Any, Literal, Union

import pydantic
from annotated_types import Len
from pydantic import AfterValidator, Discriminator, Field, Tag
from pydantic_core import core_schema

from dexik.config import yamlio
from dexik.config.expr import ExpressionError, evaluate, number_hint
from dexik.config.yamlio import Node, describe_raw, did_you_mean
from dexik.exceptions import ConfigError

__all__ = ["Invalid", "ValidationError", "load_config"]

Source = str | bytes | os.PathLike[str] | Node
#: a hint, or how to find it from the YAML node of the value (a YAML 1.1 spelling)
Hint = str | Callable[[Node], str | None] | None


class ValidationError(ConfigError):
    """A value does not match its model (located like every :class:`ConfigError`)."""


@dataclass(eq=False)
class Invalid(ValueError):  # noqa: N818 - reads naturally in checks: raise Invalid(...)
    """A value (or a cross-field rule) failed. ``at`` names the child to blame, relative to the
    checked value (its last key is reported at the key); ``detail`` ends the message when there
    is no hint."""

    message: str
    _: KW_ONLY
    at: Any = ()  # a key, an index or a sequence of them
    hint: Hint = None
    detail: str = ""

    def __post_init__(self) -> None:
        super().__init__(self.message)
        self.at = tuple(self.at) if isinstance(self.at, (list, tuple)) else (self.at,)


# -- Hints -----------------------------------------------------------------------------------------

_YAML11_TRUE, _YAML11_FALSE = {"yes", "on", "y"}, {"no", "off", "n"}
_INF_NAN = {"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan"}
_YAML11_NUMBERS = {  # spellings YAML 1.1 read as numbers, and what to write instead
    r"(?=.*_)[-+]?[0-9][0-9_]*(\.[0-9_]*)?([eE][-+]?[0-9]+)?": "YAML 1.2 has no '_' digit "
    "separators, YAML 1.1 had; write the digits only",
    r"[-+]?[0-9]+(:[0-5]?[0-9])+(\.[0-9]*)?": "YAML 1.1 read this as a base-60 number; YAML 1.2 "
    "reads a string",
    r"[-+]?0b[01_]+": "0b binary numbers are YAML 1.1; write a decimal or 0x hexadecimal number",
}


def _python_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def string_hint(node: Node, target: str) -> str | None:
    """Why a string is not the ``"number"`` or ``"bool"`` it probably was meant to be (a YAML 1.1
    spelling, quotes, a unit)."""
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
    for pattern, hint in _YAML11_NUMBERS.items():
        if re.fullmatch(pattern, text):
            return hint
    if _python_number(text):
        return "YAML 1.2 does not read this spelling as a number"
    return number_hint(text) if target == "number" else None  # a unit, a decimal comma


def quote_list(names: Iterable[Any], limit: int = 30) -> str:
    names = list(names)
    return ", ".join(repr(n) for n in names[:limit]) + (", ..." if len(names) > limit else "")


# -- Leaves ----------------------------------------------------------------------------------------


@dataclass(eq=False)
class Leaf:
    """A value, used as a field's annotation. ``native()`` is its pydantic type (the constraints
    pydantic checks, the JSON Schema); ``prepare`` reads what pydantic cannot (arithmetic text),
    ``refuse`` puts pydantic's error in dexik's words. ``leaf(value)`` is the value checked,
    ``expected()`` what it accepts; ``kinds`` (of YAML node) and ``noun`` are a model's too."""

    kinds = frozenset({"scalar"})
    noun = "items"
    nullable: bool = field(default=False, kw_only=True)

    def native(self) -> Any:
        return Any

    def expected(self) -> str:
        return "a value"

    def prepare(self, value: Any) -> Any:
        return value

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        return self.wrong(value)

    def parts(self, path: str) -> list[tuple[str, Any]]:
        """``(key path, annotation)`` of the values inside (:func:`~dexik.config.spec.walk`)."""
        return []

    def _validate(self, value: Any, handler: Any) -> Any:
        if value is None and self.nullable:
            return None
        prepared = self.prepare(value)
        try:
            return handler(prepared)
        except pydantic.ValidationError as exc:
            own = [e for e in exc.errors() if not e["loc"]]
            if not own:  # an item's error: pydantic locates it
                raise
            if isinstance(rule := own[0].get("ctx", {}).get("error"), Invalid):
                raise rule from None
            raise self.refuse(value, prepared, own[0]["type"]) from None

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        schema = handler.generate_schema(self.native())
        return core_schema.no_info_wrap_validator_function(self._validate, schema)

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        return out

    def __get_pydantic_json_schema__(self, schema: Any, handler: Any) -> dict[str, Any]:
        """The native type's schema, or null (``_validate`` lets null through, not pydantic)."""
        out = self._json(handler(schema))
        return {"anyOf": [out, {"type": "null"}]} if self.nullable else out

    @functools.cached_property
    def _adapter(self) -> pydantic.TypeAdapter[Any]:
        return pydantic.TypeAdapter(self)  # type: ignore[arg-type]

    def __call__(self, value: Any) -> Any:
        try:
            return self._adapter.validate_python(value, strict=True)
        except pydantic.ValidationError as exc:
            raise exc.errors()[0]["ctx"]["error"] from None

    def wrong(self, value: Any, hint: Hint = None, got: str | None = None) -> Invalid:
        expected = self.expected() + (" or null" if self.nullable else "")
        return Invalid(f"expected {expected}, got {got or describe_raw(value)}", hint=hint)


@dataclass(eq=False, kw_only=True)
class Number(Leaf):
    """A real number (integers too, never booleans) or arithmetic text (``pi/2 - 0.1``).

    ``min``/``max`` are inclusive, ``exclusive_min`` strict. ``finite`` (default) refuses
    ``.nan`` and the infinities; with ``finite=False`` infinities are accepted (open bounds) but
    NaN never is (it would slip through ``lower <= upper``)."""

    noun = "numbers"
    min: float | None = None
    max: float | None = None
    exclusive_min: float | None = None
    finite: bool = True

    def expected(self) -> str:
        bounds = [(">=", self.min), (">", self.exclusive_min), ("<=", self.max)]
        limits = " and ".join(f"{op} {x:g}" for op, x in bounds if x is not None)
        return f"a number {limits}".rstrip()

    def native(self) -> Any:
        """A float: ``prepare`` has evaluated the text (the JSON Schema also accepts text)."""
        inf_nan = not self.finite
        bounds = Field(ge=self.min, gt=self.exclusive_min, le=self.max, allow_inf_nan=inf_nan)
        return Annotated[float, bounds]

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        return {"anyOf": [out, {"title": "arithmetic with pi, e.g. 'pi/2'", "type": "string"}]}

    def prepare(self, value: Any) -> Any:
        try:
            x = evaluate(value) if isinstance(value, str) else value
        except ExpressionError as exc:
            arithmetic = "or an arithmetic expression such as 'pi/2 - 0.1'"
            message = f"expected {self.expected()} {arithmetic}, got {value!r}"
            hint = functools.partial(string_hint, target="number")
            raise Invalid(message, hint=hint, detail=f": {exc}") from None
        if not self.finite and isinstance(x, float) and math.isnan(x):
            raise Invalid(
                f"expected {self.expected()} (infinities allowed), got {self._got(value, x)}",
                hint="NaN is not allowed here; write .inf or -.inf for an open bound",
            )
        return x

    @staticmethod
    def _got(value: Any, x: Any) -> str:
        return f"{value!r} = {x:g}" if isinstance(value, str) else describe_raw(value)

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        got = self._got(value, prepared)
        if error == "finite_number":
            expected = self.expected().replace("a number", "a finite number")
            nan = "NaN and " if not isinstance(value, str) or math.isnan(prepared) else ""
            return Invalid(f"expected {expected}, got {got} ({nan}infinities are not allowed here)")
        why = {bool: "a boolean is not a number", int: "too large for a float"}
        return self.wrong(value, why.get(type(value)) if error.startswith("float_") else None, got)


@dataclass(eq=False, kw_only=True)
class Text(Leaf):
    """A string, optionally one of ``choices`` (an unknown one gets a did-you-mean); numbers,
    booleans and null are not strings here."""

    noun = "strings"
    choices: Sequence[str] | None = None
    min_len: int = 0

    def expected(self) -> str:
        if self.choices is not None:
            return "one of " + quote_list(self.choices)
        return "a non-empty string" if self.min_len > 0 else "a string"

    def native(self) -> Any:
        if self.choices is not None:
            return Literal[tuple(self.choices)]
        return Annotated[str, Field(min_length=self.min_len)] if self.min_len else str

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        if isinstance(value, str):
            return self.wrong(value, did_you_mean(value, list(self.choices or ())))
        scalar = not isinstance(value, (dict, list)) and value is not None
        hint = f"quote it, as in '{describe_raw(value)}', to pass a string" if scalar else None
        return self.wrong(value, hint)


class Flag(Leaf):
    """``true`` or ``false`` only: ``yes``/``no``/``on``/``off`` are strings in YAML 1.2."""

    noun = "booleans"

    def expected(self) -> str:
        return "true or false"

    def native(self) -> Any:
        return bool

    def refuse(self, value: Any, prepared: Any, error: str) -> Invalid:
        if isinstance(value, str):
            return self.wrong(value, lambda node: string_hint(node, "bool"))
        return self.wrong(value, "numbers are not booleans" if isinstance(value, int) else None)


Raw = Leaf  # anything: the value as plain data


# -- Containers: pydantic's list, dict and unions, with dexik's words for their own shape ---------


@dataclass(eq=False)
class Seq(Leaf):
    """A list of ``of`` (a leaf or a model): ``length``, or ``min_len`` to ``max_len`` items;
    ``check(items)`` returns them or raises :class:`Invalid` for a rule over the whole list."""

    kinds = frozenset({"sequence"})
    of: Any
    length: InitVar[int | None] = None
    _: KW_ONLY
    min_len: int = 0
    max_len: int | None = None
    check: Callable[[list[Any]], list[Any]] | None = None

    def __post_init__(self, length: int | None) -> None:
        if length is not None:
            self.min_len = self.max_len = length

    def expected(self) -> str:
        lo, hi = self.min_len, self.max_len
        if hi is None:
            count = f"at least {lo} " if lo > 0 else ""
        else:
            count = f"{lo} " if hi == lo else f"{lo} to {hi} " if lo > 0 else f"at most {hi} "
        return f"a list of {count}{self.of.noun}"

    def native(self) -> Any:
        items = Annotated[list[self.of], Len(self.min_len, self.max_len)]  # type: ignore[name-defined]
        return items if self.check is None else Annotated[items, AfterValidator(self.check)]

    def parts(self, path: str) -> list[tuple[str, Any]]:
        return [(f"{path}[]", self.of)]


@dataclass(eq=False)
class NameMap(Leaf):
    """``{name: of}`` in file order (at least ``min_len`` entries)."""

    kinds = frozenset({"mapping"})
    noun = "mappings"
    of: Any
    _: KW_ONLY
    min_len: int = 0

    def expected(self) -> str:
        more = f"at least {self.min_len} " if self.min_len > 0 else ""
        return f"a mapping of {more}names to {self.of.noun}"

    def prepare(self, value: Any) -> Any:
        for key in value if isinstance(value, dict) else ():
            if not isinstance(key, str):
                raise Invalid(f"bad key: expected a string, got {describe_raw(key)}", at=key)
        return value

    def native(self) -> Any:
        return Annotated[dict[str, self.of], Len(self.min_len)]  # type: ignore[name-defined]

    def parts(self, path: str) -> list[tuple[str, Any]]:
        return [(f"{path}.<name>", self.of)]


def _kind(value: Any) -> str:
    if isinstance(value, (dict, pydantic.BaseModel)):
        return "mapping"
    return "sequence" if isinstance(value, list) else "scalar"


class AnyOf(Leaf):
    """The first of ``alternatives`` (leaves, models) that accepts the value: a single value is
    tried on the single-value leaves in turn, a mapping or a list goes to the (one) alternative of
    its kind. When only one alternative is of the value's kind, its own (more precise) error is
    reported."""

    def __init__(self, *alternatives: Any, nullable: bool = False) -> None:
        super().__init__(nullable=nullable)
        self.members = {str(i): a for i, a in enumerate(alternatives)}  # by the tag of each
        self.kinds = frozenset().union(*(a.kinds for a in alternatives))

    def expected(self) -> str:
        return "one of: " + "; ".join(a.expected() for a in self.members.values())

    def _pick(self, value: Any) -> str | None:
        matching = [t for t, a in self.members.items() if _kind(value) in a.kinds]
        for tag in matching if len(matching) > 1 else ():
            with contextlib.suppress(Invalid):
                self.members[tag](value)  # a single value: the first leaf that takes it
                return tag
        return matching[0] if len(matching) == 1 else None

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        if "oneOf" in out:  # the alternatives may overlap (arithmetic text, 'auto')
            out["anyOf"] = out.pop("oneOf")
        return out

    def native(self) -> Any:
        members = tuple(Annotated[a, Tag(t)] for t, a in self.members.items())
        return Annotated[Union[members], Discriminator(self._pick)]  # noqa: UP007 - runtime

    def parts(self, path: str) -> list[tuple[str, Any]]:
        return [(path, a) for a in self.members.values()]


class Tagged(AnyOf):
    """The union of the model classes ``variants`` told apart by ``key`` (each variant's default
    value of it: ``type: Literal["line"] = "line"``); ``default``: the variant when the key is
    absent."""

    noun = "mappings"

    def __init__(self, key: str, *variants: Any, default: str | None = None) -> None:
        super().__init__(*variants)
        self.key, self.default = key, default
        self.variants = {v.model_fields[key].default: v for v in variants}
        self.members = {f"{key}={tag}": v for tag, v in self.variants.items()}
        for tag, variant in self.variants.items():
            variant.union = (key, tag, self.variants)

    def expected(self) -> str:
        return f"a mapping with {self.key}: one of {quote_list(self.variants)}"

    def prepare(self, value: Any) -> Any:
        if not isinstance(value, dict):
            raise self.wrong(value)
        if self.key not in value and self.default is None:
            raise Invalid(f"missing required key {self.key!r} (one of {quote_list(self.variants)})")
        tag = value.get(self.key, self.default)
        if not isinstance(tag, str) or tag not in self.variants:
            error = Text(choices=list(self.variants)).refuse(tag, tag, "")
            error.at = (self.key, None)  # at the value, not at the key
            raise error
        return value

    def _pick(self, value: Any) -> str:
        if isinstance(value, pydantic.BaseModel):
            return f"{self.key}={getattr(value, self.key)}"
        return f"{self.key}={value.get(self.key, self.default)}"

    def _json(self, out: dict[str, Any]) -> dict[str, Any]:
        return out  # the variants do not overlap: oneOf

    def parts(self, path: str) -> list[tuple[str, Any]]:
        return [(f"{path}[{tag}]", v) for tag, v in self.members.items()]


# -- Errors: from pydantic's location to the YAML node ---------------------------------------------


def _descend(node: Node, loc: Iterable[Any]) -> Node:
    """The node that ``loc`` names (its parts not in the document, union tags, are skipped)."""
    for part in loc:
        if (node.is_mapping and part in node) or (
            node.is_sequence and isinstance(part, int) and -len(node) <= part < len(node)
        ):
            node = node[part]
    return node


def _from_pydantic(root: Node, error: Any) -> ValidationError:
    invalid = (error.get("ctx") or {}).get("error")
    if not isinstance(invalid, Invalid):  # pragma: no cover - every leaf and model raises one
        invalid = Invalid(str(error["msg"]))
    node, key = _descend(root, (*error["loc"], *invalid.at[:-1])), None
    if invalid.at and node.is_mapping and invalid.at[-1] in node:
        key = invalid.at[-1]  # point at the key, not at its value
    else:
        node = _descend(node, invalid.at[-1:])
    hint = invalid.hint(node) if callable(invalid.hint) else invalid.hint
    empty = node.parts and node.is_null and node.text == ""
    if hint is None and empty and invalid.message.endswith("got null"):
        hint = "the value is empty"
    message = invalid.message + (f" ({hint})" if hint else invalid.detail)
    if node.alias and key is None:
        message += f" [value of alias {node.alias}]"
    return ValidationError(message, **node.where(key))


def read_config(
    source: Source, overrides: Iterable[str] = (), *, filename: str | None = None
) -> Node:
    """The document of ``source`` with its ``include`` read in and ``overrides`` applied (they may
    add keys the file leaves out: the model then refuses misspelt ones, naming ``--set``)."""
    node = source if isinstance(source, Node) else yamlio.load_yaml(source, filename=filename)
    return yamlio.apply_overrides(yamlio.resolve_includes(node), overrides, allow_new=True)


def load_config(
    source: Source,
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
    return validated.model_dump(by_alias=True, warnings=False)
