"""Safe arithmetic for numbers written as text in configuration files: ``pi/2 - 0.10``.

Only numbers, ``pi``, ``tau``, ``e``, ``inf``, the operators ``+ - * / **`` and parentheses are
allowed; the text is parsed with :mod:`ast` and evaluated by walking the tree (never ``eval``),
so nothing else can run.
"""

from __future__ import annotations

import ast
import math
import operator
import re
import warnings
from collections.abc import Callable
from typing import Any

NAMES = {"pi": math.pi, "tau": math.tau, "e": math.e, "inf": math.inf}
_OPERATORS: dict[type, Callable[..., Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.UAdd: operator.pos,
    ast.USub: operator.neg,
}
ALLOWED = "only numbers, pi, tau, e, inf, + - * / ** and parentheses are allowed"
MAX_LENGTH = 200
_RE_DECIMAL_COMMA = re.compile(r"\s*[-+]?[0-9]+,[0-9]+\s*")
_RE_WITH_UNIT = re.compile(
    r"\s*(?P<number>[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?)\s*(?P<unit>[A-Za-z]\w*)\s*"
)


class ExpressionError(ValueError):
    """The text is not an arithmetic expression of the allowed form (see the module docstring)."""


def number_hint(text: str) -> str | None:
    """Why ``text`` is probably not the number that was meant: a decimal comma, a unit."""
    if _RE_DECIMAL_COMMA.fullmatch(text):
        return f"write a decimal point, not a comma: {text.strip().replace(',', '.')}"
    match = _RE_WITH_UNIT.fullmatch(text)
    if match is not None and match["unit"] not in NAMES:
        units = "lengths are in m, angles in rad, times in s"
        return f"write the number {match['number']} without the unit {match['unit']!r}: {units}"
    return None


def _value(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
        if isinstance(node.value, bool):
            raise ExpressionError("booleans are not numbers")
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id not in NAMES:
            raise ExpressionError(f"unknown name {node.id!r}; allowed names: {sorted(NAMES)}")
        return NAMES[node.id]
    if not (isinstance(node, (ast.UnaryOp, ast.BinOp)) and type(node.op) in _OPERATORS):
        raise ExpressionError(ALLOWED)
    # the operands: one (-x) or two (x - y), in order
    args = [_value(child) for child in ast.iter_child_nodes(node) if isinstance(child, ast.expr)]
    if isinstance(node.op, ast.Pow) and abs(args[1]) > 64:
        raise ExpressionError("exponent too large (at most 64)")
    try:
        result = _OPERATORS[type(node.op)](*args)
    except ZeroDivisionError:
        raise ExpressionError("division by zero") from None
    except OverflowError:
        raise ExpressionError("the result is too large for a float") from None
    if not isinstance(result, float):  # (-8) ** (1/3) is complex in Python
        raise ExpressionError("a negative number to a fractional power is not a real number")
    return result


def evaluate(text: str) -> float:
    """The value of an arithmetic expression (see the module docstring)."""
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    try:
        with warnings.catch_warnings():  # "1if x" etc. warn before they fail: stay quiet
            warnings.simplefilter("ignore", SyntaxWarning)
            return _value(ast.parse(text.strip(), mode="eval").body)
    except SyntaxError as exc:
        raise ExpressionError(f"not an arithmetic expression ({exc.msg})") from None
