"""Tests of dexik.config.schema and the model helpers of dexik.config.spec: strict leaves,
pydantic models with located errors and hints, and their JSON Schema."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Literal

import pytest
from pydantic import model_validator

from dexik.config.expr import ExpressionError, evaluate
from dexik.config.reference import JSON_SCHEMA_DIALECT, json_schema
from dexik.config.schema import (
    AnyOf,
    Flag,
    Invalid,
    NameMap,
    Number,
    Raw,
    Seq,
    Tagged,
    Text,
    ValidationError,
    load_config,
)
from dexik.config.spec import NAME, NUM, F, Section, choice
from dexik.config.yamlio import load_yaml
from dexik.exceptions import ConfigError


class Gain(Section):
    scale: Number(exclusive_min=0) = F(description="proportional gain K = scale * I")
    lower: NUM = 0.0
    upper: NUM = 1.0

    @model_validator(mode="after")
    def _ordered(self) -> Gain:
        if self.lower > self.upper:
            raise Invalid(f"lower ({self.lower}) must be <= upper ({self.upper})", at="lower")
        return self


class Pose(Section):
    type: Literal["pose"] = "pose"
    name: NAME
    gain: Gain = F(description="feedback gain")
    weights: Seq(Number(), 3) = F([1.0, 1.0, 1.0], "per-axis weights")
    enabled: Flag() = True


class Limit(Section):
    type: Literal["limit"] = "limit"
    name: NAME
    margin: Number(min=0, max=1)
    joints: Seq(Number(min=0), min_len=1)


TASK = Tagged("type", Pose, Limit)


class Simulation(Section):
    dt: Number(exclusive_min=0) = F(0.01, "time step [s]")
    steps: Number(min=1) = 100
    record: Flag() = False
    horizon: Number(min=0, finite=False) = math.inf


class Resolution(Section):
    method: choice("pinv", "transpose", "hqp") = "hqp"
    backend: choice("daqp", "osqp", "proxqp", "quadprog") = "daqp"
    damping: AnyOf(Number(min=0), Seq(Number(min=0), 2)) = 0.0


class Config(Section):
    simulation: Simulation = F(Simulation)
    resolution: Resolution = F(Resolution)
    tasks: Seq(TASK, min_len=1)
    initial: NameMap(Number()) = F({}, "joint name -> initial angle")
    notes: Raw(nullable=True) = None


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


def error_of(text: str, model: Any = Config, **kwargs: Any) -> ValidationError:
    with pytest.raises(ValidationError) as info:
        load_config(text, model, filename="cfg.yaml", **kwargs)
    return info.value


# ------------------------------------------------------------------------------------------
# Good input
# ------------------------------------------------------------------------------------------


def test_good_config_validates_into_plain_data_with_defaults() -> None:
    value = load_config(GOOD, Config, filename="cfg.yaml")
    assert value["simulation"] == {"dt": 1e-3, "steps": 50, "record": False, "horizon": math.inf}
    assert value["resolution"] == {"method": "hqp", "backend": "daqp", "damping": 0.0}
    pose, limit = value["tasks"]
    assert pose == {
        "type": "pose",
        "name": "object",
        "gain": {"scale": 2.5, "lower": -1.0, "upper": 1.0},
        "weights": [1.0, 1.0, 1.0],
        "enabled": True,
    }
    assert limit == {"type": "limit", "name": "joints", "margin": 0.1, "joints": [0, 1, 2]}
    assert value["initial"] == {"q1": 0.1, "q2": -0.2}
    assert value["notes"] is None
    assert list(value) == ["simulation", "resolution", "tasks", "initial", "notes"]
    assert isinstance(pose["gain"]["lower"], float)  # the int -1 became a float


def test_defaults_are_fresh_copies() -> None:
    first = load_config("tasks: [{type: limit, name: l, margin: 0, joints: [1]}]", Config)
    first["simulation"]["steps"] = 7
    first["initial"]["x"] = 1.0
    again = load_config("tasks: [{type: limit, name: l, margin: 0, joints: [1]}]", Config)
    assert again["simulation"]["steps"] == 100 and again["initial"] == {}


def test_oneof_alternatives_and_arithmetic_text() -> None:
    tasks = "tasks: [{type: limit, name: l, margin: 0, joints: [1]}]\n"
    damping = [
        load_config(f"resolution: {{damping: {text}}}\n{tasks}", Config)["resolution"]["damping"]
        for text in ("0.5", "[0.1, 0.2]", "pi/4")
    ]
    assert damping == [0.5, [0.1, 0.2], pytest.approx(math.pi / 4)]
    assert Number()("pi/2") == pytest.approx(math.pi / 2)
    assert Number()("1e-3") == 0.001  # a quoted number is arithmetic text


def test_yaml_12_float_spellings_are_numbers() -> None:
    class Five(Section):
        a: NUM
        b: NUM
        c: NUM
        d: NUM
        e: Number(finite=False)

    value = load_config("a: 1e-6\nb: 1E3\nc: .5\nd: 0x10\ne: -.inf\n", Five)
    assert value == {"a": 1e-6, "b": 1000.0, "c": 0.5, "d": 16.0, "e": -math.inf}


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
        "expected a number > 0 or an arithmetic expression such as 'pi/2 - 0.1', got 'off' (YAML 1.2 reads 'off' as a string; YAML 1.1 read it",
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
        "got 'inf' = inf (infinities are not allowed here)",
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
        "steps: 0",
        "cfg.yaml:3:10: simulation.steps: ",
        "expected a number >= 1, got 0",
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
        "expected a number >= 0, got -1",
    ),
    (
        "joints: [0, 1, 2]",
        "joints: []",
        "cfg.yaml:11:13: tasks[1].joints: ",
        "expected a list of at least 1 numbers, got a list of 0 items",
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
        "got 'x': unknown name 'x'",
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


def test_error_is_a_located_config_error() -> None:
    error = error_of(GOOD.replace("type: limit", "type: limt"))
    assert isinstance(error, ConfigError) and isinstance(error, ValueError)
    assert (error.path, error.line, error.column, error.key) == ("cfg.yaml", 8, 11, "tasks[1].type")
    assert error.reason == "expected one of 'pose', 'limit', got 'limt' (did you mean 'limit'?)"
    error = error_of(GOOD.replace("steps: 50", "stepz: 50"))
    assert (error.line, error.column, error.key) == (3, 3, "simulation.stepz")
    assert error.reason.endswith("(allowed keys: dt, horizon, record, steps)")


def test_alias_values_report_the_alias_and_the_anchor() -> None:
    class WithDefaults(Section):
        defaults: Raw()
        tasks: Seq(TASK)

    text = "defaults: &g {scale: -1}\ntasks:\n  - {type: pose, name: a, gain: *g}\n"
    # the value is written at line 1, and reported through the path where it is used
    assert str(error_of(text, WithDefaults)) == (
        "cfg.yaml:1:22: tasks[0].gain.scale: expected a number > 0, got -1"
    )
    text = "defaults: &g -1\ntasks:\n  - {type: limit, name: a, margin: *g, joints: [1]}\n"
    assert str(error_of(text, WithDefaults)) == (
        "cfg.yaml:3:36: tasks[0].margin: expected a number >= 0 and <= 1, got -1 "
        "[value of alias *g (anchored at line 1, column 11)]"
    )


def test_check_rules_name_the_child_to_blame() -> None:
    class Pair(Section):
        a: NUM
        b: NUM

        @model_validator(mode="after")
        def _b(self) -> Pair:
            if self.b < 0:
                raise Invalid("b is too small", at="b")
            return self

    with pytest.raises(ValidationError, match=r"^c\.yaml:2:1: b: b is too small$"):
        load_config("a: 1\nb: -2\n", Pair, filename="c.yaml")

    def ordered(v: list[float]) -> list[float]:
        if v != sorted(v):
            raise Invalid("unsorted", at=1)
        return v

    class Sorted(Section):
        v: Seq(Number(), check=ordered)

    with pytest.raises(ValidationError, match=r"^c\.yaml:1:8: v\[1\]: unsorted$"):
        load_config("v: [3, 1, 2]", Sorted, filename="c.yaml")


def test_nullable_and_non_string_keys() -> None:
    assert Number(nullable=True)(None) is None
    with pytest.raises(Invalid, match="expected a number or null, got a list of 1 item"):
        Number(nullable=True)([1])
    with pytest.raises(ValidationError, match=r"c\.yaml:1:1: \[1\]: keys must be strings"):
        load_config("1: 2\n", Simulation, filename="c.yaml")

    class Choice(Section):
        c: Text(choices=["a", "b"], nullable=True) = None

    assert [load_config(f"c: {v}", Choice)["c"] for v in ("a", "null")] == ["a", None]
    jsonschema = pytest.importorskip("jsonschema")
    check = jsonschema.Draft202012Validator(Choice.model_json_schema()).is_valid
    assert [check({"c": v}) for v in ("a", "b", None, "x", 1)] == [True] * 3 + [False] * 2


def test_tagged_default_variant() -> None:
    class Const(Section):
        law: Literal["constant"] = "constant"
        value: NUM

    class Off(Section):
        law: Literal["off"] = "off"

    class Holder(Section):
        gain: Tagged("law", Const, Off, default="constant")

    assert load_config("gain: {value: 2}", Holder)["gain"] == {"law": "constant", "value": 2.0}
    assert load_config("gain: {law: 'off'}", Holder)["gain"] == {"law": "off"}
    message = str(error_of("gain: {law: 'off', value: 2}", Holder))
    assert "unknown key 'value'; 'value' belongs to law: constant, not to law: off" in message
    message = str(error_of("gain: [1]", Holder))
    assert (
        message
        == "cfg.yaml:1:7: gain: expected a mapping with law: one of 'constant', 'off', got a list of 1 item"
    )


# ------------------------------------------------------------------------------------------
# Overrides through load_config
# ------------------------------------------------------------------------------------------


def test_overrides_are_validated_and_name_their_origin(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(GOOD)
    value = load_config(
        path,
        Config,
        overrides=["simulation.dt=0.02", "resolution.backend=osqp", "tasks[0].gain.scale=5"],
    )
    assert value["simulation"]["dt"] == 0.02
    assert value["resolution"]["backend"] == "osqp"  # a section the file leaves out
    assert value["tasks"][0]["gain"] == {"scale": 5.0, "lower": -1.0, "upper": 1.0}
    with pytest.raises(ValidationError) as info:
        load_config(path, Config, overrides=["tasks[0].gain.scale=-5"])
    assert str(info.value) == (
        "--set tasks[0].gain.scale=-5: tasks[0].gain.scale: expected a number > 0, got -5"
    )
    with pytest.raises(ValidationError) as info:
        load_config(path, Config, overrides=["resolution.backnd=osqp"])
    assert str(info.value).startswith(
        "--set resolution.backnd=osqp: resolution.backnd: unknown key 'backnd'; "
        "did you mean 'backend'?"
    )
    with pytest.raises(ValidationError) as info:
        load_config(path, Config, overrides=["simulation.record=off"])
    assert "--set simulation.record=off: simulation.record: expected true or false" in str(
        info.value
    )


# ------------------------------------------------------------------------------------------
# JSON Schema (pydantic's model_json_schema of the models)
# ------------------------------------------------------------------------------------------


def test_json_schema_structure() -> None:
    document = Config.model_json_schema()
    assert document["type"] == "object" and document["additionalProperties"] is False
    assert document["required"] == ["tasks"]
    simulation = document["$defs"]["Simulation"]["properties"]
    assert simulation["dt"]["anyOf"][0] == {"type": "number", "exclusiveMinimum": 0}
    assert simulation["dt"]["description"] == "time step [s]"
    assert simulation["dt"]["default"] == 0.01
    resolution = document["$defs"]["Resolution"]["properties"]
    assert resolution["backend"]["enum"] == ["daqp", "osqp", "proxqp", "quadprog"]
    assert resolution["damping"]["anyOf"][1]["minItems"] == 2
    assert document["properties"]["tasks"]["minItems"] == 1
    pose = document["$defs"]["Pose"]
    assert pose["properties"]["type"]["const"] == "pose" and pose["required"] == ["name", "gain"]
    assert pose["properties"]["weights"]["default"] == [1.0, 1.0, 1.0]
    config = json_schema()
    assert config["$schema"] == JSON_SCHEMA_DIALECT and config["title"] == "dexik configuration"
    assert {"system", "levels", "resolution", "simulation"} <= set(config["properties"])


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
    Config.model_validate(instance)  # the reference: the model accepts it
    jsonschema = pytest.importorskip("jsonschema")
    document = Config.model_json_schema()
    jsonschema.Draft202012Validator.check_schema(document)
    jsonschema.Draft202012Validator(document).validate(instance)


@pytest.mark.parametrize("instance", BAD_INSTANCES)
def test_json_schema_rejects_what_validate_rejects(instance: Any) -> None:
    with pytest.raises(Exception, match="validation error"):
        Config.model_validate(instance)
    jsonschema = pytest.importorskip("jsonschema")
    assert not jsonschema.Draft202012Validator(Config.model_json_schema()).is_valid(instance)


def test_the_dexik_schema_is_a_valid_json_schema() -> None:
    document = json_schema()
    json.dumps(document, allow_nan=False)  # plain JSON: no .inf default
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.Draft202012Validator.check_schema(document)


ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))
PARTS = sorted((ROOT / "configs" / "parts").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED + PARTS, ids=lambda p: p.name)
def test_every_shipped_config_and_part_validates_against_the_dexik_schema(path: Path) -> None:
    """As an editor sees the file: ``include`` not read in. A part (configs/parts/, a file that
    others include) holds some of the top-level keys, so the keys a whole file requires do not
    apply to it; every key it holds is checked."""
    jsonschema = pytest.importorskip("jsonschema")
    document = json_schema()
    if path in PARTS:
        document = {k: v for k, v in document.items() if k != "anyOf"}
    jsonschema.Draft202012Validator(document).validate(load_yaml(path).to_python())


def test_the_dexik_schema_declares_include_and_relaxes_required_keys_for_it() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    document = json_schema()
    assert document["properties"]["include"]["type"] == "string"
    valid = jsonschema.Draft202012Validator(document).is_valid
    whole = load_yaml(ROOT / "configs" / "sphere_hqp.yaml").to_python()
    assert valid(whole)
    assert not valid({k: v for k, v in whole.items() if k != "system"})  # no include: required
    assert valid({"include": "parts/x.yaml", "name": "n"})
    assert not valid({"include": 3, "name": "n"})
    assert not valid({"include": "parts/x.yaml", "simulation": {"dt": 0}})  # keys still checked
    assert not valid({**whole, "inclde": "parts/x.yaml"})


BAD = ROOT / "tests" / "config" / "bad_configs"


@pytest.mark.parametrize(
    "name",
    [
        "dt_zero",
        "unknown_task_type",
        "yaml11_off_for_bool",
        "negative_gain_scale",
        "wrong_length_axis",
        "misspelt_top_level_key",
        "unknown_integrator",
        "missing_required_key",
    ],
)
def test_the_dexik_schema_rejects_bad_configs(name: str) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    data = load_yaml(BAD / f"{name}.yaml").to_python()
    assert not jsonschema.Draft202012Validator(json_schema()).is_valid(data)


# ------------------------------------------------------------------------------------------
# Arithmetic text: evaluated by walking its syntax tree, never by eval
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [("pi/2 - 0.1", math.pi / 2 - 0.1), ("-(2**3) * tau", -8 * math.tau), ("+e", math.e)],
)
def test_arithmetic_text_values(text: str, value: float) -> None:
    assert evaluate(text) == pytest.approx(value)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("__import__('os')", "only numbers, pi, tau, e, inf, + - * / ** and parentheses"),
        ("True", "booleans are not numbers"),
        ("not 1", "only numbers"),
        ("x + 1", "unknown name 'x'; allowed names: ['e', 'inf', 'pi', 'tau']"),
        ("9**9**9", "exponent too large (at most 64)"),
        ("(10**64)**64", "the result is too large for a float"),
        ("(-8)**(1/3)", "a negative number to a fractional power is not a real number"),
        ("1/0", "division by zero"),
        ("1 +", "not an arithmetic expression"),
        ("1" * 201, "expression longer than 200 characters"),
    ],
)
def test_arithmetic_text_errors(text: str, reason: str) -> None:
    with pytest.raises(ExpressionError, match=re.escape(reason)):
        evaluate(text)
