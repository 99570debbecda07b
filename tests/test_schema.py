"""Tests of dexik.config.schema: strict validation with located errors, and JSON Schema output."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dexik.config.schema import (
    JSON_SCHEMA_DIALECT,
    Bool,
    Dict,
    Float,
    Int,
    Invalid,
    List,
    Mapping,
    OneOf,
    Raw,
    Str,
    Tagged,
    ValidationError,
    Vector,
    json_schema,
    load_config,
)
from dexik.config.yamlio import load_yaml
from dexik.exceptions import ConfigError, TaskError


@dataclass(frozen=True)
class Gain:
    scale: float
    lower: float = 0.0
    upper: float = 1.0

    def __post_init__(self) -> None:
        if self.scale > 1e6:
            raise TaskError(f"gain scale {self.scale} is unreasonably large")


def bounds_ordered(value: Any) -> Invalid | None:
    lower = value["lower"] if isinstance(value, dict) else value.lower
    upper = value["upper"] if isinstance(value, dict) else value.upper
    if lower > upper:
        return Invalid(f"lower ({lower}) must be <= upper ({upper})", at="lower")
    return None


GAIN = Mapping(
    {
        "scale": Float(exclusive_min=0, description="proportional gain K = scale * I"),
        "lower": Float(default=0.0),
        "upper": Float(default=1.0),
    },
    into=Gain,
    check=bounds_ordered,
    description="feedback gain",
)

TASK = Tagged(
    "type",
    {
        "pose": Mapping(
            {
                "name": Str(min_len=1),
                "gain": GAIN,
                "weights": Vector(3, default=(1.0, 1.0, 1.0), description="per-axis weights"),
                "enabled": Bool(default=True),
            }
        ),
        "limit": Mapping(
            {
                "name": Str(min_len=1),
                "margin": Float(min=0, max=1),
                "joints": List(Int(min=0), min_len=1),
            }
        ),
    },
    description="one task of the stack",
)

CONFIG = Mapping(
    {
        "simulation": Mapping(
            {
                "dt": Float(exclusive_min=0, default=0.01, description="time step [s]"),
                "steps": Int(min=1, default=100),
                "record": Bool(default=False),
                "horizon": Float(min=0, finite=False, default=math.inf),
            },
            default={},
        ),
        "resolution": Mapping(
            {
                "method": Str(choices=["pinv", "transpose", "hqp"], default="hqp"),
                "backend": Str(choices=["daqp", "osqp", "proxqp", "quadprog"], default="daqp"),
                "damping": OneOf(Float(min=0), Vector(2, of=Float(min=0)), default=0.0),
            },
            default={},
        ),
        "tasks": List(TASK, min_len=1),
        "initial": Dict(Float(), description="joint name -> initial angle"),
        "notes": Raw(nullable=True, default=None),
    },
    required=["tasks"],
)

GOOD = """\
simulation:
  dt: 1e-3
  steps: 50
tasks:
  - type: pose
    name: object
    gain: {scale: 2.5, lower: -1}
  - type: limit
    name: joints
    margin: 0.1
    joints: [0, 1, 2]
initial:
  q1: 0.1
  q2: -0.2
"""


def error_of(text: str, schema: Any = CONFIG, **kwargs: Any) -> ValidationError:
    with pytest.raises(ValidationError) as info:
        load_config(text, schema, filename="cfg.yaml", **kwargs)
    return info.value


# ------------------------------------------------------------------------------------------
# Good input
# ------------------------------------------------------------------------------------------


def test_good_config_validates_into_plain_data_with_defaults() -> None:
    value = load_config(GOOD, CONFIG, filename="cfg.yaml")
    assert value["simulation"] == {"dt": 1e-3, "steps": 50, "record": False, "horizon": math.inf}
    assert value["resolution"] == {"method": "hqp", "backend": "daqp", "damping": 0.0}
    pose, limit = value["tasks"]
    assert pose == {
        "type": "pose",
        "name": "object",
        "gain": Gain(scale=2.5, lower=-1.0, upper=1.0),
        "weights": (1.0, 1.0, 1.0),
        "enabled": True,
    }
    assert limit == {"type": "limit", "name": "joints", "margin": 0.1, "joints": [0, 1, 2]}
    assert value["initial"] == {"q1": 0.1, "q2": -0.2}
    assert value["notes"] is None
    assert list(value) == ["simulation", "resolution", "tasks", "initial", "notes"]
    assert isinstance(value["simulation"]["steps"], int)
    assert isinstance(pose["gain"].lower, float)  # the int -1 became a float


def test_defaults_are_fresh_copies() -> None:
    schema = Mapping({"items": List(Int(), default=[1, 2])})
    first = schema.validate({})
    first["items"].append(3)
    assert schema.validate({}) == {"items": [1, 2]}


def test_optional_field_without_default_is_left_out() -> None:
    schema = Mapping({"a": Int(), "b": Int()}, required=["a"])
    assert schema.validate({"a": 1}) == {"a": 1}


def test_vector_as_array_and_oneof_alternatives() -> None:
    assert np.array_equal(Vector(2, as_array=True).validate([1, 2.5]), np.array([1.0, 2.5]))
    damping = OneOf(Float(min=0), Vector(2, of=Float(min=0)))
    assert damping.validate(0.5) == 0.5
    assert damping.validate([0.1, 0.2]) == (0.1, 0.2)


def test_yaml_12_float_spellings_are_numbers() -> None:
    node = load_yaml("a: 1e-6\nb: 1E3\nc: .5\nd: 0x10\ne: -.inf\n")
    schema = Mapping({k: Float(finite=k != "e") for k in "abcde"})
    assert schema.validate(node) == {"a": 1e-6, "b": 1000.0, "c": 0.5, "d": 16.0, "e": -math.inf}


# ------------------------------------------------------------------------------------------
# Malformed input: each error with its exact location, key path and reason
# ------------------------------------------------------------------------------------------

CASES = [
    # (replace this, with that, "file:line:column: key path: " prefix, reason fragment)
    (
        "scale: 2.5",
        "scale: -3",
        "cfg.yaml:7:19: tasks[0].gain.scale: ",
        "expected a number > 0, got -3",
    ),
    (
        "dt: 1e-3",
        "dt: off",
        "cfg.yaml:2:7: simulation.dt: ",
        "expected a number > 0, got 'off' (YAML 1.2 reads 'off' as a string; YAML 1.1 read it",
    ),
    (
        "dt: 1e-3",
        "dt: '1e-3'",
        "cfg.yaml:2:7: simulation.dt: ",
        "got '1e-3' (the value is quoted, so it is a string; remove the quotes)",
    ),
    (
        "dt: 1e-3",
        "dt: 1_000.5",
        "cfg.yaml:2:7: simulation.dt: ",
        "YAML 1.2 has no '_' digit separators",
    ),
    ("dt: 1e-3", "dt: 1:30", "cfg.yaml:2:7: simulation.dt: ", "base-60"),
    (
        "dt: 1e-3",
        "dt: .nan",
        "cfg.yaml:2:7: simulation.dt: ",
        "expected a finite number > 0, got .nan (NaN and infinities are not allowed here)",
    ),
    (
        "dt: 1e-3",
        "dt: .inf",
        "cfg.yaml:2:7: simulation.dt: ",
        "expected a finite number > 0, got .inf",
    ),
    (
        "dt: 1e-3",
        "dt: inf",
        "cfg.yaml:2:7: simulation.dt: ",
        "got 'inf' (write .inf, -.inf or .nan, the YAML 1.2 spellings)",
    ),
    (
        "dt: 1e-3",
        "dt: true",
        "cfg.yaml:2:7: simulation.dt: ",
        "expected a number > 0, got true (a boolean is not a number)",
    ),
    (
        "dt: 1e-3",
        "dt: [1]",
        "cfg.yaml:2:7: simulation.dt: ",
        "expected a number > 0, got a list of 1 item",
    ),
    (
        "steps: 50",
        "steps: 5.0",
        "cfg.yaml:3:10: simulation.steps: ",
        "expected an integer >= 1, got 5.0 (write 5 without a decimal point or exponent)",
    ),
    (
        "steps: 50",
        "steps: 0",
        "cfg.yaml:3:10: simulation.steps: ",
        "expected an integer >= 1, got 0",
    ),
    (
        "steps: 50",
        "steps: 50\n  record: no",
        "cfg.yaml:4:11: simulation.record: ",
        "expected true or false, got 'no' (YAML 1.2 reads 'no' as a string, not a boolean as "
        "YAML 1.1 did; write false)",
    ),
    (
        "steps: 50",
        "steps: 50\n  record: On",
        "cfg.yaml:4:11: simulation.record: ",
        "write true)",
    ),
    (
        "steps: 50",
        "steps: 50\n  record: 1",
        "cfg.yaml:4:11: simulation.record: ",
        "expected true or false, got 1 (numbers are not booleans)",
    ),
    (
        "steps: 50",
        "stesp: 50",
        "cfg.yaml:3:3: simulation.stesp: ",
        "unknown key 'stesp'; did you mean 'steps'? (allowed keys: dt, horizon, record, steps)",
    ),
    (
        "initial:",
        "intial:",
        "cfg.yaml:12:1: intial: ",
        "unknown key 'intial'; did you mean 'initial'?",
    ),
    (
        "type: limit",
        "type: limt",
        "cfg.yaml:8:11: tasks[1].type: ",
        "expected one of 'pose', 'limit', got 'limt' (did you mean 'limit'?)",
    ),
    (
        "  - type: limit\n",
        "  - kind: limit\n",
        "cfg.yaml:8:5: tasks[1]: ",
        "missing required key 'type' (one of 'pose', 'limit')",
    ),
    (
        "    margin: 0.1\n",
        "",
        "cfg.yaml:8:5: tasks[1]: ",
        "missing required key 'margin' (required keys: name, margin, joints)",
    ),
    (
        "margin: 0.1",
        "margin: 1.5",
        "cfg.yaml:10:13: tasks[1].margin: ",
        "expected a number >= 0 and <= 1, got 1.5",
    ),
    (
        "joints: [0, 1, 2]",
        "joints: [0, -1, 2]",
        "cfg.yaml:11:17: tasks[1].joints[1]: ",
        "expected an integer >= 0, got -1",
    ),
    (
        "joints: [0, 1, 2]",
        "joints: []",
        "cfg.yaml:11:13: tasks[1].joints: ",
        "expected a list of at least 1 integers, got a list of 0 items",
    ),
    (
        "name: object",
        "name: object\n    weights: [1, 2]",
        "cfg.yaml:7:14: tasks[0].weights: ",
        "expected a list of 3 numbers, got a list of 2 items",
    ),
    (
        "name: object",
        "name: object\n    weights: [1, 2, x]",
        "cfg.yaml:7:21: tasks[0].weights[2]: ",
        "expected a number, got 'x'",
    ),
    (
        "name: object",
        "name: 3",
        "cfg.yaml:6:11: tasks[0].name: ",
        "expected a non-empty string, got 3 (quote it, as in '3', to pass a string)",
    ),
    (
        "gain: {scale: 2.5, lower: -1}",
        "gain: {scale: 2.5, lower: 3, upper: 2}",
        "cfg.yaml:7:24: tasks[0].gain.lower: ",
        "lower (3.0) must be <= upper (2.0)",
    ),
    (
        "gain: {scale: 2.5, lower: -1}",
        "gain: {scale: 2e7}",
        "cfg.yaml:7:11: tasks[0].gain: ",
        "invalid Gain: gain scale 20000000.0 is unreasonably large",
    ),
    (
        "gain: {scale: 2.5, lower: -1}",
        "gain: {scael: 2.5}",
        "cfg.yaml:7:12: tasks[0].gain.scael: ",
        "unknown key 'scael'; did you mean 'scale'?",
    ),
    ("q2: -0.2", "q2: null", "cfg.yaml:14:7: initial.q2: ", "expected a number, got null"),
    ("q2: -0.2", "7: -0.2", "cfg.yaml:14:3: initial[7]: ", "bad key: expected a string, got 7"),
    (
        "tasks:\n",
        "resolution: {backend: osq}\ntasks:\n",
        "cfg.yaml:4:23: resolution.backend: ",
        "expected one of 'daqp', 'osqp', 'proxqp', 'quadprog', got 'osq' (did you mean 'osqp'?)",
    ),
    (
        "tasks:\n",
        "resolution: {damping: -1}\ntasks:\n",
        "cfg.yaml:4:23: resolution.damping: ",
        "expected a number >= 0, got -1",  # the only scalar alternative reports itself
    ),
    (
        "tasks:\n",
        "resolution: {damping: {a: 1}}\ntasks:\n",
        "cfg.yaml:4:23: resolution.damping: ",
        "expected one of: a number >= 0; a list of 2 numbers, got a mapping",
    ),
]


@pytest.mark.parametrize(("old", "new", "prefix", "reason"), CASES)
def test_malformed_values_are_located(old: str, new: str, prefix: str, reason: str) -> None:
    assert old in GOOD
    message = str(error_of(GOOD.replace(old, new, 1)))
    assert message.startswith(prefix), message
    assert reason in message, message


def test_missing_required_top_level_key_and_null_document() -> None:
    error = error_of("simulation: {dt: 0.1}\n")
    assert str(error).startswith("cfg.yaml:1:1: missing required key 'tasks'")
    assert error.key is None
    assert str(error_of("")) == (
        "cfg.yaml:1:1: expected a mapping with keys simulation, resolution, tasks, initial, "
        "notes, got null"
    )


def test_error_carries_value_expected_and_allowed() -> None:
    error = error_of(GOOD.replace("type: limit", "type: limt"))
    assert isinstance(error, ConfigError) and isinstance(error, ValueError)
    assert (error.path, error.line, error.column, error.key) == ("cfg.yaml", 8, 11, "tasks[1].type")
    assert error.value == "limt"
    assert error.expected == "one of 'pose', 'limit'"
    assert error.allowed == ("pose", "limit")
    assert error.hint == "did you mean 'limit'?"
    error = error_of(GOOD.replace("steps: 50", "stepz: 50"))
    assert error.allowed == ("dt", "horizon", "record", "steps")


def test_alias_values_report_the_alias_and_the_anchor() -> None:
    text = "defaults: &g {scale: -1}\ntasks:\n  - {type: pose, name: a, gain: *g}\n"
    schema = Mapping({"defaults": Raw(), "tasks": List(TASK)})
    with pytest.raises(ValidationError) as info:
        load_config(text, schema, filename="cfg.yaml")
    # the value is written at line 1, but it is used (and reported) through its alias path
    assert str(info.value) == ("cfg.yaml:1:22: tasks[0].gain.scale: expected a number > 0, got -1")


def test_check_callables_false_string_and_valueerror() -> None:
    def positive_sum(v: dict[str, int]) -> bool:
        return v["a"] + v["b"] > 0

    node = load_yaml("a: 1\nb: -2\n", filename="c.yaml")
    schema = Mapping({"a": Int(), "b": Int()}, check=positive_sum)
    with pytest.raises(ValidationError, match=r"^c\.yaml:1:1: failed the check positive_sum$"):
        schema.validate(node)
    schema = Mapping({"a": Int(), "b": Int()}, check=lambda v: "a must exceed b" * (v["a"] < 5))
    with pytest.raises(ValidationError, match=r"^c\.yaml:1:1: a must exceed b$"):
        schema.validate(node)

    def raises(v: dict[str, int]) -> None:
        raise Invalid("b is too small", at="b")

    with pytest.raises(ValidationError, match=r"^c\.yaml:2:1: b: b is too small$"):
        Mapping({"a": Int(), "b": Int()}, check=raises).validate(node)
    sorted_list = List(
        Float(), check=lambda v: None if v == sorted(v) else Invalid("unsorted", at=1)
    )
    with pytest.raises(ValidationError, match=r"^c\.yaml:1:5: \[1\]: unsorted$"):
        sorted_list.validate(load_yaml("[3, 1, 2]", filename="c.yaml"))

    def value_error(v: float) -> None:
        raise ValueError("too round")

    with pytest.raises(ValidationError, match=r"^c\.yaml:1:4: a: too round$"):
        Mapping({"a": Float(check=value_error)}, extra="ignore").validate(node)


def test_extra_allow_and_ignore() -> None:
    data = {"a": 1, "zz": [1, {"b": 2}]}
    assert Mapping({"a": Int()}, extra="allow").validate(data) == data
    assert Mapping({"a": Int()}, extra="ignore").validate(data) == {"a": 1}
    with pytest.raises(ValidationError, match="unknown key 'zz'"):
        Mapping({"a": Int()}).validate(data)


def test_nullable_and_non_string_keys() -> None:
    assert Float(nullable=True).validate(None) is None
    with pytest.raises(ValidationError, match="expected a number or null, got 'x'"):
        Float(nullable=True).validate("x")
    with pytest.raises(ValidationError, match=r"c\.yaml:1:1: \[1\]: keys must be strings"):
        Mapping({"a": Int()}).validate(load_yaml("1: 2\n", filename="c.yaml"))


def test_schema_definition_errors() -> None:
    with pytest.raises(ConfigError, match="not among the fields"):
        Mapping({"a": Int()}, required=["b"])
    with pytest.raises(ConfigError, match="extra must be"):
        Mapping({}, extra="keep")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="default_tag"):
        Tagged("type", {"a": Mapping({})}, default_tag="b")


def test_tagged_default_variant_and_into_without_key() -> None:
    @dataclass
    class Const:
        value: float

    law = Tagged(
        "law",
        {"constant": Mapping({"value": Float()}, into=Const), "off": Mapping({})},
        default_tag="constant",
    )
    assert law.validate({"value": 2}) == Const(2.0)
    assert law.validate({"law": "constant", "value": 2}) == Const(2.0)
    assert law.validate({"law": "off"}) == {"law": "off"}


# ------------------------------------------------------------------------------------------
# Overrides through load_config
# ------------------------------------------------------------------------------------------


def test_overrides_are_validated_and_name_their_origin(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(GOOD)
    value = load_config(
        path,
        CONFIG,
        overrides=["simulation.dt=0.02", "resolution.backend=osqp", "tasks[0].gain.scale=5"],
    )
    assert value["simulation"]["dt"] == 0.02
    assert value["resolution"]["backend"] == "osqp"  # a section the file leaves out
    assert value["tasks"][0]["gain"] == Gain(5.0, -1.0, 1.0)
    with pytest.raises(ValidationError) as info:
        load_config(path, CONFIG, overrides=["tasks[0].gain.scale=-5"])
    assert str(info.value) == (
        "--set tasks[0].gain.scale=-5: tasks[0].gain.scale: expected a number > 0, got -5"
    )
    with pytest.raises(ValidationError) as info:
        load_config(path, CONFIG, overrides=["resolution.backnd=osqp"])
    assert str(info.value).startswith(
        "--set resolution.backnd=osqp: resolution.backnd: unknown key 'backnd'; "
        "did you mean 'backend'?"
    )
    with pytest.raises(ValidationError) as info:
        load_config(path, CONFIG, overrides=["simulation.record=off"])
    assert "--set simulation.record=off: simulation.record: expected true or false" in str(
        info.value
    )


# ------------------------------------------------------------------------------------------
# JSON Schema
# ------------------------------------------------------------------------------------------


def test_json_schema_structure() -> None:
    document = json_schema(CONFIG, title="dexik configuration", schema_id="urn:dexik:config")
    assert document["$schema"] == JSON_SCHEMA_DIALECT
    assert document["$id"] == "urn:dexik:config" and document["title"] == "dexik configuration"
    assert document["type"] == "object" and document["additionalProperties"] is False
    assert document["required"] == ["tasks"]
    simulation = document["properties"]["simulation"]
    assert simulation["default"] == {}
    assert simulation["properties"]["dt"] == {
        "type": "number",
        "exclusiveMinimum": 0,
        "description": "time step [s]",
        "default": 0.01,
    }
    assert "default" not in simulation["properties"]["horizon"]  # inf is not JSON
    assert simulation["properties"]["steps"] == {"type": "integer", "minimum": 1, "default": 100}
    resolution = document["properties"]["resolution"]["properties"]
    assert resolution["backend"]["enum"] == ["daqp", "osqp", "proxqp", "quadprog"]
    assert resolution["damping"]["anyOf"][1] == {
        "type": "array",
        "items": {"type": "number", "minimum": 0},
        "minItems": 2,
        "maxItems": 2,
    }
    tasks = document["properties"]["tasks"]
    assert tasks["minItems"] == 1
    task = tasks["items"]
    assert task["description"] == "one task of the stack"
    assert task["properties"] == {"type": {"enum": ["pose", "limit"]}} and task["required"] == [
        "type"
    ]
    pose_if, pose_then = task["allOf"][0]["if"], task["allOf"][0]["then"]
    assert pose_if == {"properties": {"type": {"const": "pose"}}, "required": ["type"]}
    assert pose_then["properties"]["type"] == {"const": "pose"}
    assert pose_then["required"] == ["name", "gain"]
    assert pose_then["properties"]["weights"]["default"] == [1.0, 1.0, 1.0]
    gain = pose_then["properties"]["gain"]
    assert gain["description"] == "feedback gain" and gain["required"] == ["scale"]
    assert document["properties"]["initial"]["additionalProperties"] == {"type": "number"}
    assert document["properties"]["notes"] == {"anyOf": [{}, {"type": "null"}], "default": None}
    assert Str(choices=["a"], nullable=True).to_json_schema() == {
        "type": ["string", "null"],
        "enum": ["a", None],
    }
    json.dumps(document)  # plain JSON


def _mini_validate(instance: Any, schema: dict[str, Any]) -> bool:
    """A small JSON Schema checker for the keywords this module emits (independent of it)."""
    types = {
        "object": lambda v: isinstance(v, dict),
        "array": lambda v: isinstance(v, list),
        "string": lambda v: isinstance(v, str),
        "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "boolean": lambda v: isinstance(v, bool),
        "null": lambda v: v is None,
    }
    if "type" in schema:
        wanted = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(types[t](instance) for t in wanted):
            return False
    if "enum" in schema and instance not in schema["enum"]:
        return False
    if "const" in schema and instance != schema["const"]:
        return False
    if isinstance(instance, (int, float)) and not isinstance(instance, bool):
        if "minimum" in schema and not instance >= schema["minimum"]:
            return False
        if "maximum" in schema and not instance <= schema["maximum"]:
            return False
        if "exclusiveMinimum" in schema and not instance > schema["exclusiveMinimum"]:
            return False
    if isinstance(instance, list):
        if len(instance) < schema.get("minItems", 0):
            return False
        if len(instance) > schema.get("maxItems", math.inf):
            return False
        if "items" in schema and not all(_mini_validate(i, schema["items"]) for i in instance):
            return False
    if isinstance(instance, dict):
        if any(k not in instance for k in schema.get("required", [])):
            return False
        props = schema.get("properties", {})
        for k, v in instance.items():
            extra = schema.get("additionalProperties", True)
            sub = props.get(k, extra)
            if sub is False or (isinstance(sub, dict) and not _mini_validate(v, sub)):
                return False
    if "anyOf" in schema and not any(_mini_validate(instance, s) for s in schema["anyOf"]):
        return False
    if "not" in schema and _mini_validate(instance, schema["not"]):
        return False
    for part in schema.get("allOf", []):
        if "if" in part:
            if _mini_validate(instance, part["if"]) and not _mini_validate(instance, part["then"]):
                return False
        elif not _mini_validate(instance, part):
            return False
    return True


GOOD_INSTANCES = [
    load_yaml(GOOD).to_python(),
    {"tasks": [{"type": "limit", "name": "l", "margin": 0, "joints": [1]}], "notes": None},
]
BAD_INSTANCES = [
    {},  # no tasks
    {"tasks": []},
    {"tasks": [{"type": "pose", "name": "p", "gain": {"scale": 0}}]},  # scale must be > 0
    {"tasks": [{"type": "pose", "name": "p", "gain": {"scale": 1}, "weights": [1, 2]}]},
    {"tasks": [{"type": "limit", "name": "l", "margin": 0.1}]},  # joints missing
    {"tasks": [{"type": "lmit", "name": "l", "margin": 0.1, "joints": [1]}]},
    {"tasks": [{"type": "limit", "name": "l", "margin": 0, "joints": [1], "gain": {}}]},
    {"tasks": [{"type": "limit", "name": "l", "margin": 0, "joints": [1]}], "extra": 1},
    {
        "simulation": {"record": "no"},
        "tasks": [{"type": "limit", "name": "l", "margin": 0, "joints": [1]}],
    },
]


@pytest.mark.parametrize("instance", GOOD_INSTANCES)
def test_json_schema_accepts_what_validate_accepts(instance: Any) -> None:
    CONFIG.validate(instance)  # the reference: our own validator accepts it
    document = json_schema(CONFIG)
    assert _mini_validate(instance, document)
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.Draft202012Validator.check_schema(document)
    jsonschema.Draft202012Validator(document).validate(instance)


@pytest.mark.parametrize("instance", BAD_INSTANCES)
def test_json_schema_rejects_what_validate_rejects(instance: Any) -> None:
    with pytest.raises(ValidationError):
        CONFIG.validate(instance)
    document = json_schema(CONFIG)
    assert not _mini_validate(instance, document)
    jsonschema = pytest.importorskip("jsonschema")
    assert not jsonschema.Draft202012Validator(document).is_valid(instance)
