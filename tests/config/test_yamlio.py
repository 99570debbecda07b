"""Tests of dexik.config.yamlio: safe YAML 1.2 loading, locations, limits, overrides, dumping."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruamel.yaml import YAML

from config_text import inline_includes
from dexik.config.yamlio import (
    apply_overrides,
    dump_yaml,
    format_key_path,
    load_yaml,
    parse_key_path,
    resolve_includes,
)
from dexik.exceptions import ConfigError


def load_error(text: str, **kwargs: object) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_yaml(text, filename="cfg.yaml", **kwargs)  # type: ignore[arg-type]
    return info.value


# ------------------------------------------------------------------------------------------
# Malformed documents: exact location, key path and reason
# ------------------------------------------------------------------------------------------

MALFORMED = [
    # (text, "file:line:column: key: " prefix, a fragment of the reason)
    (
        "simulation:\n  dt: 0.01\n  steps: [1, 2\n  method: pinv\n",
        "cfg.yaml:4:9: ",
        "expected ',' or ']', but got ':' (while parsing a flow sequence started at line 3",
    ),
    ("a: b: c\n", "cfg.yaml:1:5: ", "mapping values are not allowed here"),
    ("a:\n\t- 1\n", "cfg.yaml:2:1: ", "found character '\\t' that cannot start any token"),
    ("a: 'unterminated\n", "cfg.yaml:2:1: ", "found unexpected end of stream"),
    ("a: 1\n b: 2\n", "cfg.yaml:2:3: ", "mapping values are not allowed here"),
    ("a: x\x07y\n", "cfg.yaml:1:5: ", "unacceptable character #x0007"),
    (
        "tasks:\n  - name: a\n    gain:\n      scale: 1\n      scale: 2\n",
        "cfg.yaml:5:7: tasks[0].gain.scale: ",
        "duplicate key 'scale': first defined at line 4, column 7, again at line 5, column 7",
    ),
    (
        "a: 1\nb: 2\na: 3\n",
        "cfg.yaml:3:1: a: ",
        "duplicate key 'a': first defined at line 1, column 1, again at line 3",
    ),
    ("{x: 1, y: 2, x: 3}\n", "cfg.yaml:1:14: x: ", "first defined at line 1, column 2"),
    (
        "run: !!python/object/apply:os.system ['echo pwned']\n",
        "cfg.yaml:1:6: run: ",
        "tag !!python/object/apply:os.system is not allowed: python tags are never constructed",
    ),
    (
        "tasks:\n  - law: !!python/name:os.system\n",
        "cfg.yaml:2:10: tasks[0].law: ",
        "tag !!python/name:os.system is not allowed",
    ),
    (
        "x: [1, !!python/object/new:os.system {}]\n",
        "cfg.yaml:1:8: x[1]: ",
        "tag !!python/object/new:os.system is not allowed",
    ),
    (
        "%TAG !py! tag:yaml.org,2002:python/\n---\na: !py!object:os.system {}\n",
        "cfg.yaml:3:4: a: ",
        "tag !!python/object:os.system is not allowed",
    ),
    ("? !!python/name:os.system\n: 1\n", "cfg.yaml:1:3: ", "python tags are never constructed"),
    ("a: !vector [1, 2]\n", "cfg.yaml:1:4: a: ", "tag !vector is not allowed: unknown tag"),
    ("a: !!binary aGVsbG8=\n", "cfg.yaml:1:4: a: ", "not a YAML 1.2 core tag"),
    ("a: !!set {x}\n", "cfg.yaml:1:4: a: ", "tag !!set is not allowed"),
    ("a: !!int 1.5\n", "cfg.yaml:1:4: a: ", "'1.5' is not a valid !!int value"),
    ("a: !!float 0x1F\n", "cfg.yaml:1:4: a: ", "'0x1F' is not a valid !!float value"),
    ("a: !!bool yes\n", "cfg.yaml:1:4: a: ", "'yes' is not a YAML 1.2 bool"),
    ("a: *nowhere\n", "cfg.yaml:1:4: a: ", "undefined alias *nowhere"),
    ("a: &x [1, *x]\n", "cfg.yaml:1:11: a[1]: ", "recursive alias *x"),
    ("a: 1\n---\nb: 2\n", "cfg.yaml:2:1: ", "expected a single YAML document"),
    ("%YAML 1.1\n---\na: yes\n", "cfg.yaml:2:1: ", "unsupported %YAML 1.1 directive"),
    ("[1, 2]: x\n", "cfg.yaml:1:1: ", "mapping keys must be single values"),
    ("d:\n  <<: 3\n", 'cfg.yaml:2:7: d["<<"]: ', "the merge key '<<' needs a mapping"),
]


@pytest.mark.parametrize(("text", "prefix", "reason"), MALFORMED)
def test_malformed_documents_name_line_column_and_key(text: str, prefix: str, reason: str) -> None:
    message = str(load_error(text))
    assert message.startswith(prefix), message
    assert reason in message, message
    assert "\n" not in message  # one line


def test_error_attributes_are_set() -> None:
    error = load_error("a:\n  b: 1\n  b: 2\n")
    assert (error.path, error.line, error.column, error.key) == ("cfg.yaml", 3, 3, "a.b")
    assert isinstance(error, ValueError)


def test_python_tags_never_execute(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    text = f"a: !!python/object/apply:os.system ['touch {marker}']\n"
    error = load_error(text)
    assert "cfg.yaml:1:4: a:" in str(error)
    assert not marker.exists()


def test_alias_bomb_is_refused_while_reading() -> None:
    # "Billion laughs": 10**9 nodes after expansion, a few hundred bytes of text.
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        refs = ", ".join([f"*a{i - 1}"] * 10)
        lines.append(f"a{i}: &a{i} [{refs}]")
    error = load_error("\n".join(lines) + "\n")
    # a_i has 1 + 10 * size(a_(i-1)) nodes: 11, 111, ..., 111111 for a4. With the 10 keys
    # and the root, a0..a4 make 123471 nodes; the first alias of a5 (line 6, column 10)
    # adds 111111 and crosses the limit of 200000.
    assert str(error) == (
        "cfg.yaml:6:10: a5[0]: the document has more than 200000 nodes after alias expansion "
        "(alias *a4 expands to 111111 nodes) (alias bomb?); simplify it or raise max_nodes"
    )


def test_alias_bomb_limit_is_configurable() -> None:
    text = "a: &a [1, 2, 3]\nb: [*a, *a, *a]\n"  # root + 2 keys + 4 + 1 + 3 * 4 = 20 nodes
    assert load_yaml(text, max_nodes=20).to_python()["b"] == [[1, 2, 3]] * 3
    error = load_error(text, max_nodes=19)
    assert str(error).startswith("cfg.yaml:2:13: b[2]: the document has more than 19 nodes")


def test_nesting_depth_limit_direct_and_through_aliases() -> None:
    error = load_error("[" * 150 + "]" * 150)
    assert str(error).startswith("cfg.yaml:1:101: ")
    assert "nested deeper than the limit of 100 levels" in str(error)
    deep = "a: &d " + "[" * 60 + "]" * 60 + "\nb: " + "[" * 50 + "*d" + "]" * 50 + "\n"
    error = load_error(deep)
    assert "alias *d nests collections deeper than the limit of 100" in str(error)
    assert error.line == 2 and error.column == 54


def test_too_large_file_is_refused_before_parsing(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("a: [" + "1, " * 800_000 + "1]\n")
    with pytest.raises(ConfigError) as info:
        load_yaml(path)
    assert str(info.value).startswith(f"{path}: file is ")
    assert "larger than the limit of 2097152 bytes" in str(info.value)
    with pytest.raises(ConfigError, match="limit of 10 bytes"):
        load_yaml("a: 1\nb: 22\n", max_bytes=10)


def test_invalid_utf8_is_located(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(b"a: 1\nb: caf\xe9\n")
    with pytest.raises(ConfigError) as info:
        load_yaml(path)
    assert (info.value.line, info.value.column) == (2, 7)
    assert "not valid UTF-8 (byte 0xe9)" in str(info.value)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_yaml(tmp_path / "none.yaml")
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_yaml("configs/does-not-exist.yaml")


# ------------------------------------------------------------------------------------------
# Scalars: the YAML 1.2 core schema
# ------------------------------------------------------------------------------------------

CORE_SCALARS = [
    ("1e-6", 1e-6),
    ("1E+3", 1000.0),
    ("-.5", -0.5),
    ("1.", 1.0),
    ("+12", 12),
    ("012", 12),
    ("0o17", 15),
    ("0x1F", 31),
    (".inf", math.inf),
    ("-.Inf", -math.inf),
    ("true", True),
    ("FALSE", False),
    ("~", None),
    ("Null", None),
    ("", None),
    # YAML 1.1 spellings that YAML 1.2 reads as strings
    ("off", "off"),
    ("no", "no"),
    ("Yes", "Yes"),
    ("y", "y"),
    ("1:30", "1:30"),
    ("1_000", "1_000"),
    ("0b101", "0b101"),
    ("inf", "inf"),
    ("nan", "nan"),
    ("2024-01-01", "2024-01-01"),
    ("1e", "1e"),
]


@pytest.mark.parametrize(("text", "expected"), CORE_SCALARS)
def test_core_schema_resolution(text: str, expected: object) -> None:
    for document in (f"v: {text}\n", f"- {text}\n", f"{{v: {text}}}\n"):  # block and flow
        node = load_yaml(document)
        value = node["v" if node.is_mapping else 0].scalar
        assert type(value) is type(expected)
        assert value == expected


def test_nan_and_explicit_and_quoted_scalars() -> None:
    node = load_yaml(
        "a: .NaN\nb: '1e-6'\nc: !!str 3\nd: !!float 3\ne: ! 12\nf: \"true\"\ng: |\n  x\n"
    )
    assert math.isnan(node["a"].scalar)
    assert node["b"].scalar == "1e-6" and node["b"].style == "'"
    assert node["c"].scalar == "3" and node["c"].tag == "!!str"
    assert node["d"].scalar == 3.0 and isinstance(node["d"].scalar, float)
    assert node["e"].scalar == "12"
    assert node["f"].scalar == "true"
    assert node["g"].scalar == "x\n"


DOCUMENTS = [
    "a: 1\nb: [1, 2.5, -3e-2]\nc: {d: null, e: true}\n",
    "- x\n- 'quoted # not a comment'\n- \"esc\\tape\"\n- |\n  block\n  text\n- >\n  folded\n  text\n",
    "tasks:\n  - name: pose\n    weight: 1.0e+2\n  - name: limit\n    margin: .inf\n",
    "base: &b {x: 1, y: [1, 2]}\nuse: *b\nlist: [*b, *b]\n",
    "empty_map: {}\nempty_list: []\nnull_value:\nkey with spaces: v\n'quoted key': 2\n",
    'unicode: "\\u00e9t\\u00e9"\nplain: été\n',
]


@pytest.mark.parametrize("text", DOCUMENTS)
def test_plain_data_agrees_with_ruamel_safe_load(text: str) -> None:
    reference = YAML(typ="safe", pure=True).load(text)
    assert load_yaml(text).to_python() == reference


def test_empty_document_is_null() -> None:
    node = load_yaml("# only a comment\n")
    assert node.is_null and node.to_python() is None


# ------------------------------------------------------------------------------------------
# Node
# ------------------------------------------------------------------------------------------

SAMPLE = """\
simulation:
  dt: 0.01
  duration: 2.0
defaults: &gain
  scale: 1.0
tasks:
  - name: pose
    gain: *gain
  - name: limit
    gain:
      <<: *gain
      lower: -1
"""


def test_node_locations_and_key_paths() -> None:
    root = load_yaml(SAMPLE, filename="configs/x.yaml")
    dt = root["simulation"]["dt"]
    assert (dt.file, dt.line, dt.column, dt.path) == ("configs/x.yaml", 2, 7, "simulation.dt")
    assert dt.location() == "configs/x.yaml:2:7"
    lower = root["tasks"][1]["gain"]["lower"]
    assert (lower.line, lower.column, lower.path) == (12, 14, "tasks[1].gain.lower")
    assert root["tasks"][-1].path == "tasks[1]"
    assert root.is_mapping and root["tasks"].is_sequence and dt.is_scalar
    assert list(root) == ["simulation", "defaults", "tasks"]
    assert [n.path for n in root["tasks"]] == ["tasks[0]", "tasks[1]"]
    assert "simulation" in root and "nothing" not in root
    assert len(root["tasks"]) == 2


def test_alias_nodes_have_their_own_path_and_location() -> None:
    root = load_yaml(SAMPLE, filename="x.yaml")
    aliased = root["tasks"][0]["gain"]
    assert (aliased.line, aliased.column) == (8, 11)  # where *gain is written
    assert aliased.alias == "*gain (anchored at line 4, column 11)"  # at '&gain'
    scale = aliased["scale"]
    assert scale.path == "tasks[0].gain.scale"  # path of use, text of definition
    assert (scale.line, scale.column) == (5, 10)


def test_merge_key_explicit_keys_win() -> None:
    data = load_yaml(SAMPLE).to_python()
    assert data["tasks"][1]["gain"] == {"scale": 1.0, "lower": -1}
    text = "a: &a {x: 1, y: 1}\nb: &b {y: 2, z: 2}\nc:\n  <<: [*a, *b]\n  z: 3\n"
    assert load_yaml(text).to_python()["c"] == {"x": 1, "y": 1, "z": 3}


def test_to_python_copies_aliases_independently() -> None:
    data = load_yaml("a: &a [1, 2]\nb: *a\n").to_python()
    data["a"].append(3)
    assert data["b"] == [1, 2]


def test_node_is_read_only_and_errors_are_located() -> None:
    root = load_yaml(SAMPLE, filename="x.yaml")
    with pytest.raises(AttributeError):
        root._raw = None  # type: ignore[misc]
    with pytest.raises(AttributeError):
        root.line = 1  # type: ignore[misc]
    with pytest.raises(ConfigError) as info:
        root["simulation"]["dtt"]
    assert str(info.value).startswith("x.yaml:2:3: simulation: missing key 'dtt'")
    assert "did you mean 'dt'?" in str(info.value)
    with pytest.raises(ConfigError, match=r"x\.yaml:7:3: tasks: index 5 out of range"):
        root["tasks"][5]
    with pytest.raises(ConfigError, match=r"x\.yaml:2:7: simulation\.dt: expected a mapping"):
        root["simulation"]["dt"]["x"]
    error = root["simulation"].error("bad key", key="duration")
    assert str(error) == "x.yaml:3:3: simulation.duration: bad key"


def test_key_path_formatting_round_trips() -> None:
    parts = ("tasks", 2, "gain", "scale")
    assert format_key_path(parts) == "tasks[2].gain.scale"
    odd = ("a", "x.y", 0, 'q"uote', "b")
    text = format_key_path(odd)
    assert text == 'a["x.y"][0]["q\\"uote"].b'
    assert parse_key_path(text) == odd
    assert parse_key_path("a['x y'].b") == ("a", "x y", "b")
    for bad in ["", "a..b", "a[x]", ".a", "a[1"]:
        with pytest.raises(ConfigError):
            parse_key_path(bad)


def test_path_or_text_and_bytes(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("a: 1\n")
    assert load_yaml(path).file == str(path)
    assert load_yaml(str(path))["a"].scalar == 1
    assert load_yaml(b"\xef\xbb\xbfa: 2\n")["a"].scalar == 2  # UTF-8 BOM
    assert load_yaml("a: 3")["a"].file == "<string>"


# ------------------------------------------------------------------------------------------
# Overrides
# ------------------------------------------------------------------------------------------


def test_overrides_replace_values_and_keep_the_input() -> None:
    root = load_yaml(SAMPLE, filename="x.yaml")
    new = apply_overrides(
        root,
        [
            "simulation.dt=1e-3",
            "tasks[1].gain.scale=5",
            "tasks[0].name='0.5'",
            "simulation.duration=[1, 2, {a: off}]",
            "defaults=null",
            "tasks[-1].gain.lower=2",
        ],
    )
    data = new.to_python()
    assert data["simulation"] == {"dt": 1e-3, "duration": [1, 2, {"a": "off"}]}
    assert data["tasks"][1]["gain"] == {"scale": 5, "lower": 2}
    assert data["tasks"][0]["name"] == "0.5"
    assert data["defaults"] is None
    assert data["tasks"][0]["gain"] == {"scale": 1.0}  # the alias target is untouched
    assert root.to_python() == load_yaml(SAMPLE).to_python()  # input unchanged
    scale = new["tasks"][1]["gain"]["scale"]
    assert scale.file == "--set tasks[1].gain.scale=5" and scale.line is None
    assert scale.path == "tasks[1].gain.scale"
    assert str(scale.error("expected a number > 10, got 5")) == (
        "--set tasks[1].gain.scale=5: tasks[1].gain.scale: expected a number > 10, got 5"
    )
    inner = new["simulation"]["duration"][2]["a"]
    assert inner.file == "--set simulation.duration=[1, 2, {a: off}]"
    assert new["simulation"].key_location("duration") == ("x.yaml", 3, 3)  # the key stays
    assert new["tasks"][0]["name"].file.startswith("--set")
    # untouched values keep their location
    assert new["tasks"][0]["gain"].location() == "x.yaml:8:11"


OVERRIDE_ERRORS = [
    (
        "simulation.dtt=0.1",
        "--set simulation.dtt=0.1: x.yaml:2:3: simulation: missing key 'dtt'; "
        "did you mean 'dt'? (valid keys: dt, duration)",
    ),
    (
        "simulaton.dt=0.1",
        "--set simulaton.dt=0.1: x.yaml:1:1: missing key 'simulaton'; "
        "did you mean 'simulation'? (valid keys: simulation, defaults, tasks)",
    ),
    (
        "tasks[2].name=x",
        "--set tasks[2].name=x: x.yaml:7:3: tasks: index 2 out of range for a list of 2 items",
    ),
    (
        "tasks.name=x",
        "--set tasks.name=x: x.yaml:7:3: tasks: expected a mapping, got a list of 2 items; use an "
        "index such as tasks[0]",
    ),
    ("simulation.dt.x=1", "--set simulation.dt.x=1: x.yaml:2:7: simulation.dt: expected a mapping"),
    ("simulation.dt", "--set simulation.dt: expected KEY=VALUE"),
    ("simulation.dt=a: b", "must be a single YAML value or a flow collection"),
    ("simulation.dt=[1,", "YAML syntax error: expected the node content"),
    ("simulation.dt=!!python/name:os.system", "tag !!python/name:os.system is not allowed"),
    ("simulation.dt=1\n---\n2", "expected a single YAML document"),
    ("simulation.dt=x\udcffy", "not valid UTF-8 (byte 0xed) at character 2 of the value"),
]


@pytest.mark.parametrize(("override", "expected"), OVERRIDE_ERRORS)
def test_override_errors(override: str, expected: str) -> None:
    root = load_yaml(SAMPLE, filename="x.yaml")
    with pytest.raises(ConfigError) as info:
        apply_overrides(root, [override])
    message = str(info.value)
    assert message.startswith(f"--set {override}: ") and expected in message, message


def test_allow_new_creates_missing_keys() -> None:
    root = load_yaml(SAMPLE, filename="x.yaml")
    new = apply_overrides(root, ["resolution.backend=osqp", "simulation.seed=3"], allow_new=True)
    data = new.to_python()
    assert data["resolution"] == {"backend": "osqp"} and data["simulation"]["seed"] == 3
    assert new.key_location("resolution") == ("--set resolution.backend=osqp", None, None)
    with pytest.raises(ConfigError, match="index"):
        apply_overrides(root, ["tasks[4]=1"], allow_new=True)
    with pytest.raises(ConfigError, match="resolution: missing key 0"):  # not a list
        apply_overrides(root, ["resolution[0]=1"], allow_new=True)


# ------------------------------------------------------------------------------------------
# Dumping
# ------------------------------------------------------------------------------------------


def test_dump_is_stable_readable_and_quotes_ambiguous_strings() -> None:
    data = {
        "z": 1,
        "a": [1.0, 2e-6, float("inf"), -float("inf")],
        "b": {"off": "off", "x": "1e-6", "n": None, "t": True, "v": "1.2.3", "s": "hi"},
        "c": [{"k": 1}, {"k": [1, 2]}],
        "e": [],
    }
    text = dump_yaml(data)
    assert text == (
        "z: 1\n"
        "a: [1.0, 2.0e-06, .inf, -.inf]\n"
        "b:\n"
        "  'off': 'off'\n"
        "  x: '1e-6'\n"
        "  'n': null\n"
        "  t: true\n"
        "  v: '1.2.3'\n"
        "  s: hi\n"
        "c:\n"
        "  - k: 1\n"
        "  - k: [1, 2]\n"
        "e: []\n"
    )
    assert load_yaml(text).to_python() == data
    # PyYAML-style YAML 1.1 readers also get the strings back as strings:
    reference = YAML(typ="safe", pure=True)
    reference.version = (1, 1)
    assert reference.load(text)["b"]["off"] == "off"
    assert dump_yaml(data, sort_keys=True).splitlines()[0] == "a: [1.0, 2.0e-06, .inf, -.inf]"


AMBIGUOUS = [
    "off",
    "Yes",
    "y",
    "=",
    "1e-6",
    "+.5e3",
    "-.5",
    ".5e3",
    "1_000",
    "0b101",
    "0o17",
    "012",
]
AMBIGUOUS += ["1:30", "2024-01-01", "1.2.3", ".inf", "-.NaN", "null", "~", "", "TRUE", "<<", "0x1F"]


@pytest.mark.parametrize("text", AMBIGUOUS)
def test_dumped_strings_read_back_as_strings_in_yaml_1_1_and_1_2(text: str) -> None:
    dumped = dump_yaml({"k": text, text: [text]})
    assert load_yaml(dumped).to_python() == {"k": text, text: [text]}
    reader = YAML(typ="safe", pure=True)
    reader.version = (1, 1)
    assert reader.load(dumped) == {"k": text, text: [text]}, dumped


def test_dump_accepts_nodes_and_tuples_and_refuses_objects() -> None:
    node = load_yaml("a: &x [1, 2]\nb: *x\n")
    assert dump_yaml(node) == "a: [1, 2]\nb: [1, 2]\n"  # no anchors in the output
    shared = {"q": 1}
    assert dump_yaml({"a": shared, "b": [shared]}) == "a:\n  q: 1\nb:\n  - q: 1\n"
    assert dump_yaml({"t": (np.float64(2.0), 3)}) == "t: [2.0, 3]\n"  # a float subclass
    for bad in (object(), np.array([0.5]), np.int64(3)):
        with pytest.raises(ConfigError, match="cannot use a value of type"):
            dump_yaml({"a": bad})
    loop: list[object] = []
    loop.append(loop)
    with pytest.raises(ConfigError, match="recursive"):
        dump_yaml(loop)


scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**20), max_value=10**20)
    | st.floats(allow_nan=False)
    | st.text(max_size=12)
    | st.sampled_from(["off", "no", "1e-6", "0x10", "1:30", "null", "~", "<<", "- a", "#x"])
    | st.sampled_from(["+.5e3", "-.5", "1_000", "0b101", "2024-01-01", "y", "=", "1.2.3", "0o7"])
)
plain_data = st.recursive(
    scalars,
    lambda children: (
        st.lists(children, max_size=4)
        | st.dictionaries(st.text(max_size=8) | st.sampled_from(["on", "1"]), children, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None)
@given(plain_data)
def test_dump_then_load_round_trips(data: object) -> None:
    assert load_yaml(dump_yaml(data)).to_python() == data


# ------------------------------------------------------------------------------------------
# Includes
# ------------------------------------------------------------------------------------------


def _files(tmp_path: Path, **texts: str) -> Path:
    for name, text in texts.items():
        (tmp_path / f"{name}.yaml").parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f"{name}.yaml").write_text(text)
    return tmp_path / "main.yaml"


def include_error(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        resolve_includes(load_yaml(path))
    return info.value


def test_include_reads_the_keys_in_at_its_place_with_their_own_locations(tmp_path: Path) -> None:
    main = _files(
        tmp_path,
        main="name: x\ninclude: part.yaml\nlevels: [1]\n",
        part="# the shared part\nsystem:\n  hand: {name: h}\ntrajectory: &t [1, 2]\nalso: *t\n",
    )
    node = resolve_includes(load_yaml(main))
    assert list(node) == ["name", "system", "trajectory", "also", "levels"]
    assert node.to_python()["also"] == [1, 2]
    hand = node["system"]["hand"]["name"]
    assert (hand.file, hand.line, hand.column) == (str(tmp_path / "part.yaml"), 3, 16)
    assert node.key_location("system") == (str(tmp_path / "part.yaml"), 2, 1)
    assert node["also"].alias == "*t (anchored at line 4, column 13)"
    assert node["levels"].location() == f"{main}:3:9"
    assert str(node["system"]["hand"].error("bad", key="name")) == (
        f"{tmp_path / 'part.yaml'}:3:10: system.hand.name: bad"
    )
    # overrides reach included values
    new = apply_overrides(node, ["system.hand.name=g"])
    assert new["system"]["hand"]["name"].file == "--set system.hand.name=g"
    assert new["trajectory"].file == str(tmp_path / "part.yaml")


def test_nested_includes_and_inline_includes(tmp_path: Path) -> None:
    main = _files(
        tmp_path,
        main="# main\nname: x\ninclude: sub/a.yaml  # shared\n\nlast: 1\n",
        **{"sub/a": "# a\n\ninclude: b.yaml\nmiddle: 2\n", "sub/b": "first: {k: 1}\n"},
    )
    node = resolve_includes(load_yaml(main))
    assert node.to_python() == {"name": "x", "first": {"k": 1}, "middle": 2, "last": 1}
    assert node["first"]["k"].file == str(tmp_path / "sub" / "b.yaml")
    text = inline_includes(main)
    assert text == "# main\nname: x\nfirst: {k: 1}\nmiddle: 2\n\nlast: 1\n"
    assert load_yaml(text).to_python() == node.to_python()


INCLUDE_ERRORS = [
    # (files, the file and line:column of the error, key, fragment); a cycle is refused at the
    # include that closes it
    ({"main": "a: 1\ninclude: none.yaml\n"}, "main:2:1", "include", "cannot include"),
    ({"main": "include: [x.yaml]\n"}, "main:1:10", "include", "expected a file name"),
    ({"main": "include: p.yaml\n", "p": "- 1\n"}, "main:1:1", "include", "must be a mapping"),
    ({"main": "include: p.yaml\nb: 2\n", "p": "b: 1\n"}, "main:2:1", "b", "also read from"),
    ({"main": "include: p.yaml\n", "p": "include: main.yaml\n"}, "p:1:1", "include", "cycle"),
    ({"main": "include: main.yaml\n"}, "main:1:1", "include", "include cycle"),
]


@pytest.mark.parametrize(("files", "where", "key", "fragment"), INCLUDE_ERRORS)
def test_include_errors_are_located(
    files: dict[str, str], where: str, key: str, fragment: str, tmp_path: Path
) -> None:
    error = include_error(_files(tmp_path, **files))
    name, line, column = where.split(":")
    expected = (str(tmp_path / f"{name}.yaml"), int(line), int(column), key)
    assert (error.path, error.line, error.column, error.key) == expected
    assert fragment in str(error) and "\n" not in str(error)


def test_an_error_inside_an_included_file_is_located_there(tmp_path: Path) -> None:
    main = _files(tmp_path, main="include: p.yaml\n", p="a: 1\na: 2\n")
    error = include_error(main)
    assert (error.path, error.line, error.key) == (str(tmp_path / "p.yaml"), 2, "a")
    assert "duplicate key 'a'" in str(error)
    _files(tmp_path, p="a: !!python/name:os.system\n")
    assert "python tags are never constructed" in str(include_error(main))
