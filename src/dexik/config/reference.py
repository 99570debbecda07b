"""The YAML reference and the JSON Schema of the configuration, from its models.

:func:`fields` walks :data:`dexik.config.spec.CONFIG` and yields one :class:`Field` per key (its
path, such as ``levels[].tasks[][type=joint_limit].variable``, what it accepts, its default and
description); :func:`markdown` is ``docs/yaml_reference.md``, :func:`json_schema` what
``dexik schema`` prints.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any

from pydantic.json_schema import GenerateJsonSchema
from pydantic_core import PydanticUndefined

from dexik.config import spec

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


@dataclass(frozen=True)
class Field:
    """One key of the configuration."""

    path: str
    accepts: str
    default: str | None
    description: str


def _default(info: Any) -> str | None:
    if info.default_factory is not None:  # a mapping with its own defaults (or its variant)
        union = getattr(info.default_factory, "union", None)
        return json.dumps({union[0]: union[1]}) if union else "{}"
    if info.default is PydanticUndefined:
        return None
    return json.dumps(info.default, default=str).replace("Infinity", ".inf")


def fields() -> list[Field]:
    """Every field of the configuration, in declaration order."""
    return [
        Field(path, spec.expected(ann), _default(info), info.description or "")
        for path, ann, info, _ in spec.walk("", spec.CONFIG)
    ]


class _FiniteDefaults(GenerateJsonSchema):
    """pydantic's JSON Schema without the defaults that JSON cannot write (``.inf``)."""

    def default_schema(self, schema: Any) -> Any:
        out = super().default_schema(schema)
        try:
            json.dumps(out.get("default"), allow_nan=False)
        except ValueError:
            del out["default"]
        return out


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a configuration file, for editors."""
    document = spec.CONFIG.model_json_schema(schema_generator=_FiniteDefaults)
    return {"$schema": JSON_SCHEMA_DIALECT, **document, "title": "dexik configuration"}


def markdown() -> str:
    """The YAML reference as a Markdown page (one table row per field)."""
    lines = [
        "# YAML reference",
        "",
        "Generated from the configuration models (`python -m dexik.config.reference`); every",
        "number may also be written as arithmetic text with `pi` (`pi/2 - 0.10`). A path",
        "`a[type=x].b` is the key `b` of the variant `x` of `a`; `[]` is any list item and",
        "`<name>` any key of a mapping of named entries. The options that need more than a",
        "line are explained in the [configuration notes](configuration.md).",
        "",
        "| key | accepts | default | description |",
        "|---|---|---|---|",
    ]
    for f in fields():
        default = "" if f.default is None else f"`{f.default}`"
        cells = [f"`{f.path}`", f.accepts, default, f.description]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover - documentation build
    sys.stdout.write(markdown())
