"""Safe arithmetic for numbers written as text in configuration files: ``pi/2 - 0.10``.

Only numbers, ``pi``, ``tau``, ``e``, ``inf``, the operators ``+ - * / **`` and parentheses are
allowed; the text is parsed with :mod:`ast` and evaluated by walking the tree (never ``eval``),
so nothing else can run.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from typing import Any

from dexik.config.schema import Float
from dexik.config.yamlio import Node

NAMES = {"pi": math.pi, "tau": math.tau, "e": math.e, "inf": math.inf}
_BINARY: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNARY: dict[type, Callable[[float], float]] = {ast.UAdd: operator.pos, ast.USub: operator.neg}
MAX_LENGTH = 200


class ExpressionError(ValueError):
    pass


def evaluate(text: str) -> float:
    """The value of an arithmetic expression (see the module docstring)."""
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not an arithmetic expression ({exc.msg})") from None

    def walk(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            if isinstance(node.value, bool):
                raise ExpressionError("booleans are not numbers")
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in NAMES:
            return NAMES[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left, right = walk(node.left), walk(node.right)
            if isinstance(node.op, ast.Pow) and abs(right) > 64:
                raise ExpressionError("exponent too large (at most 64)")
            try:
                return _BINARY[type(node.op)](left, right)
            except ZeroDivisionError:
                raise ExpressionError("division by zero") from None
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](walk(node.operand))
        if isinstance(node, ast.Name):
            raise ExpressionError(f"unknown name {node.id!r}; allowed names: {sorted(NAMES)}")
        raise ExpressionError(
            "only numbers, pi, tau, e, inf, + - * / ** and parentheses are allowed"
        )

    return walk(tree)


class Number(Float):
    """A :class:`Float` that also accepts arithmetic text such as ``pi/2 - 0.10``."""

    def _convert(self, node: Node) -> float:
        value = node.scalar if node.is_scalar else None
        if isinstance(value, str):
            try:
                result = evaluate(value)
            except ExpressionError as exc:
                raise node.error(
                    f"expected {self.expected()} or an arithmetic expression such as 'pi/2 - 0.1', "
                    f"got {value!r}: {exc}"
                ) from None
            if self.finite and not math.isfinite(result):
                raise node.error(f"expected a finite number, got {value!r} = {result}")
            if not self._in_bounds(result):
                raise node.error(f"expected {self.expected()}, got {value!r} = {result:g}")
            return result
        return super()._convert(node)

    def _json(self) -> dict[str, Any]:
        return {
            "anyOf": [
                super()._json(),
                {"type": "string", "description": "arithmetic with pi, e.g. 'pi/2 - 0.1'"},
            ]
        }
