"""dexik sweep: studies on a two-worker Dask LocalCluster over loopback (short runs, large dt)."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from dexik.exceptions import ConfigError
from dexik.study.cases import check_bases, expand
from dexik.study.execute import build_case, run_case
from dexik.study.loading import load_study
from dexik.study.report import write_report
from dexik.study.runner import run_study
from dexik.study.spec import json_schema

ROOT = Path(__file__).resolve().parents[2]
BAR_HQP = ROOT / "configs" / "bar_hqp.yaml"
STUDIES = sorted((ROOT / "configs" / "studies").glob("*.yaml"))


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=":0",
        silence_logs=50,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def write(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


GRID = f"""\
name: grid
base: {BAR_HQP}
set:
  simulation.duration: 0.5
  outputs.figures: false
grid:
  resolution.backend: [daqp, osqp]
  simulation.dt: [0.02, 0.05]
"""


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_grid_runs_complete_and_rerun_recomputes_nothing(tmp_path: Path, scheduler: str) -> None:
    study = load_study(write(tmp_path, "grid.yaml", GRID))
    done = run_study(study, tmp_path / "out", scheduler=scheduler)
    assert (done.cases, done.computed, done.statuses) == (4, 4, {"ok": 4})
    rows = read_rows(tmp_path / "out" / "results.csv")
    assert len(rows) == 4 and len({r["case"] for r in rows}) == 4
    header = list(rows[0])
    assert header[:6] == [
        "case",
        "status",
        "base",
        "variation",
        "resolution.backend",
        "simulation.dt",
    ]
    for col in (
        "steps",
        "pose_error.max",
        "signals.q3.min",
        "signals.q3.max",
        "signals.d13.final",
        "statuses.final",
        "failures",
        "timing.step_median_us",
        "wall_s",
    ):
        assert col in header, col
    assert {(r["resolution.backend"], r["simulation.dt"]) for r in rows} == {
        ("daqp", "0.02"),
        ("daqp", "0.05"),
        ("osqp", "0.02"),
        ("osqp", "0.05"),
    }
    for r in rows:  # each row is its own case's run: 0.5 s at dt
        assert int(r["steps"]) == round(0.5 / float(r["simulation.dt"])) + 1
        assert r["backend"] == r["resolution.backend"]
        counts = [int(r[k]) for k in header if k.startswith("statuses.") and r[k]]
        assert sum(counts) == int(r["steps"])
    before = (tmp_path / "out" / "results.jsonl").read_text()
    again = run_study(load_study(tmp_path / "grid.yaml"), tmp_path / "out", scheduler=scheduler)
    assert (again.computed, again.skipped) == (0, 4)
    assert (tmp_path / "out" / "results.jsonl").read_text() == before
    assert read_rows(tmp_path / "out" / "results.csv") == rows
    report = write_report(tmp_path / "out").read_text()
    assert "| bar_hqp / resolution.backend=daqp, simulation.dt=0.02 | 1 | 1 | 0 | 0 |" in report
    assert (tmp_path / "out" / "pose_error.png").stat().st_size > 1000


def test_a_failing_case_is_recorded_and_the_study_goes_on(tmp_path: Path, scheduler: str) -> None:
    text = GRID.replace("[daqp, osqp]", "[daqp, no_such_backend]").replace("[0.02, 0.05]", "[0.05]")
    done = run_study(
        load_study(write(tmp_path, "s.yaml", text)), tmp_path / "o", scheduler=scheduler
    )
    assert done.statuses == {"ok": 1, "error": 1}
    rows = {r["resolution.backend"]: r for r in read_rows(tmp_path / "o" / "results.csv")}
    assert rows["daqp"]["status"] == "ok" and rows["daqp"]["error"] == ""
    assert rows["no_such_backend"]["status"] == "error"
    assert "no_such_backend" in rows["no_such_backend"]["error"]
    assert rows["no_such_backend"]["steps"] == ""


def test_a_killed_study_resumes_without_recomputing(tmp_path: Path, scheduler: str) -> None:
    text = GRID.replace("[0.02, 0.05]", "[0.01, 0.0125, 0.02, 0.025, 0.04, 0.05]").replace(
        "duration: 0.5", "duration: 1.0"
    )
    study = write(tmp_path, "s.yaml", text)
    out = tmp_path / "o"
    journal = out / "results.jsonl"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dexik.cli",
            "sweep",
            str(study),
            "--out",
            str(out),
            "--scheduler",
            scheduler,
            "--no-report",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    with journal.open("a") as fh:  # a row torn by the kill
        fh.write('{"case": "bar_hqp-torn", "sta')
    before = {json.loads(x)["case"]: x for x in journal.read_text().splitlines()[:-1]}
    assert len(before) >= 2
    done = run_study(load_study(study), out, scheduler=scheduler)
    assert done.cases == 12 and done.skipped == len(before) and done.computed == 12 - len(before)
    after = [json.loads(x) for x in journal.read_text().splitlines()[len(before) + 1 :]]
    assert {r["case"] for r in after}.isdisjoint(before)  # finished cases were not run again
    rows = read_rows(out / "results.csv")
    assert len(rows) == 12 and all(r["status"] == "ok" for r in rows)
    assert [r["case"] for r in rows] == [c.id for c in expand(load_study(study))]


def test_case_ids_are_deterministic_and_random_draws_reproducible(tmp_path: Path) -> None:
    text = f"""\
base: {BAR_HQP}
random:
  n: 5
  seed: 3
  vary:
    simulation.dt: {{uniform: [0.01, 0.02]}}
    resolution.backend: {{choice: [daqp, osqp]}}
    levels[1].tasks[0].gain: {{normal: [100.0, 5.0]}}
"""
    a = expand(load_study(write(tmp_path, "a.yaml", text)))
    b = expand(load_study(write(tmp_path, "b.yaml", text)))
    assert [c.id for c in a] == [c.id for c in b] and len({c.id for c in a}) == 5
    dts = [c.values["simulation.dt"] for c in a]
    assert all(0.01 <= v <= 0.02 for v in dts) and len(set(dts)) == 5
    assert {c.values["resolution.backend"] for c in a} <= {"daqp", "osqp"}
    assert a[0].overrides[0] == f"simulation.dt={dts[0]!r}"
    c = expand(load_study(write(tmp_path, "c.yaml", text.replace("seed: 3", "seed: 4"))))
    assert not {x.id for x in c} & {x.id for x in a}


def test_shifted_contacts_are_closed_by_the_configuration() -> None:
    shifted = ["system.contacts[0].xi=-0.2", "system.contacts[2].xi=0.55"]
    with pytest.raises(ConfigError, match="does not close at the initial state"):
        build_case(str(BAR_HQP), [*shifted, "system.initial.closure=check"])
    exp = build_case(str(BAR_HQP), shifted)  # closure: auto solves from the given state
    assert float(np.max(np.abs(exp.model.closure_residuals(exp.x0)))) < 1e-9
    names = exp.model.variable_names
    assert exp.x0[names.index("xi_1")] == -0.2 and exp.x0[names.index("xi_3")] == 0.55


BAD = [
    ("base: x.yaml\nbogus: 1\n", "2:1", "bogus: unknown key; allowed here:"),
    (
        "base: x.yaml\nrandom:\n  n: 3\n  vary:\n    simulation.dt: {uniform: [0.2, 0.1]}\n",
        "5:5",
        "needs a < b",
    ),
    (
        "base: x.yaml\nrandom:\n  n: 3\n  vary:\n    simulation.dt: {gauss: [0, 1]}\n",
        "5:21",
        "gauss: unknown key; allowed here: choice, normal, uniform",
    ),
    ("base: x.yaml\nrandom:\n  n: 0\n  vary: {a: {choice: [1]}}\n", "3:3", "random.n:"),
    ("set: {a: 1}\n", "1:1", "give either 'base: FILE' or 'bases"),
    ("base: x.yaml\ngrid:\n  simulation.dt: []\n", "2:1", "has no values"),
    ("base: x.yaml\nset:\n  a.b: ${k * 2}\n", "3:3", "$k is not a varied parameter"),
    ("base: x.yaml\ngrid:\n  $k: [1, 2]\n", "3:3", "parameter $k is not used"),
    ("base: x.yaml\ngrid:\n  a..b: [1, 2]\n", "3:3", "malformed key path"),
    ("base: x.yaml\ngrid:\n  $k: [1]\nset:\n  a: ${__import__('os')}\n", "5:3", "only numbers"),
    ("base: [x\n", "2:1", "YAML syntax"),
    ("- 1\n", "1:1", "a study file is a mapping"),
    ("base: x.yaml\ngrid:\n  $k: [1]\nset:\n  a: ${k.real}\n", "5:3", "only numbers"),
    ("base: x.yaml\ngrid:\n  $k: [1]\nset:\n  a: ${k +}\n", "5:3", "malformed expression"),
    ("base: x.yaml\nbases: {}\n", "1:1", "give either"),
]


@pytest.mark.parametrize(("text", "where", "message"), BAD)
def test_bad_study_files_give_located_errors(
    tmp_path: Path, text: str, where: str, message: str
) -> None:
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}:{where}: "), str(info.value)
    assert message in str(info.value)


_BOMB = "".join(
    f"{k}: &{k} [{', '.join([f'*{prev}' if prev else '1'] * 10)}]\n"
    for prev, k in zip(["", "a", "b", "c", "d", "e"], "abcdef", strict=True)
)
HOSTILE = [
    (
        "base: !!python/object/apply:os.system ['true']\n",
        "1:7",
        "python tags are never constructed",
    ),
    (_BOMB + "base: x.yaml\n", "6:8", "alias bomb"),
    ("base: &a [*a]\n", "1:11", "recursive alias"),
    ("base: x.yaml\nbase: y.yaml\n", "2:1", "duplicate key 'base'"),
    ("base:\n" + "  - " * 200 + "x\n", None, "nest"),
]


@pytest.mark.parametrize(("text", "where", "message"), HOSTILE)
def test_study_files_are_read_with_the_configs_guards(
    tmp_path: Path, text: str, where: str | None, message: str
) -> None:
    """A study file goes through dexik's safe loader: no tag constructed, alias bombs,
    recursive aliases, duplicate keys and deep nesting refused, located."""
    path = write(tmp_path, "hostile.yaml", text)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}:{where or ''}"), str(info.value)
    assert message in str(info.value)


def test_a_bad_key_path_is_located_in_the_study_before_anything_runs(tmp_path: Path) -> None:
    path = write(tmp_path, "s.yaml", f"base: {BAR_HQP}\ngrid:\n  simulation.dtt: [0.1, 0.2]\n")
    study = load_study(path)
    with pytest.raises(ConfigError) as info:
        check_bases(study, expand(study))
    assert str(info.value).startswith(f"{path}:3:3: grid"), str(info.value)
    assert "dtt" in str(info.value)
    missing = write(tmp_path, "m.yaml", "base: nowhere.yaml\n")
    study = load_study(missing)
    with pytest.raises(
        ConfigError, match=r"m.yaml:1:1: base: configuration file .* does not exist"
    ):
        check_bases(study, expand(study))


def test_json_schema_accepts_the_shipped_studies_and_rejects_a_typo() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    from ruamel.yaml import YAML

    schema = json_schema()
    for path in STUDIES:
        jsonschema.validate(YAML(typ="safe", pure=True).load(path.read_text()), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"base": "x.yaml", "grid": {"a": [1]}, "grd": {}}, schema)


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_shipped_studies_validate_and_a_tiny_slice_runs(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    for backend, module in (("quadprog", "quadprog"), ("piqp", "piqp"), ("highs", "highspy")):
        if re.search(rf"\b{backend}\b", text):  # a backend of the [backends] extra
            pytest.importorskip(module, reason=f"{backend} comes with the [backends] extra")
    study = load_study(path)
    cases = expand(study)
    assert len(cases) >= 200
    check_bases(study, cases)
    first: dict[str, object] = {}
    for c in cases:
        first.setdefault(c.base, c)
    for c in first.values():
        d = dataclasses.asdict(c)  # type: ignore[call-overload]
        d["overrides"] = [*d["overrides"], "simulation.duration=0.3"]
        row = run_case(d)
        assert row["status"] == "ok", row.get("error")
        assert row["steps"] == round(0.3 / 0.01) + 1


def test_cli_sweep_schema_and_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    from dexik.cli import main

    assert main(["sweep", "--schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "dexik study"
    assert main(["sweep", "--out", "x"]) == 2
    assert "give STUDY.yaml and --out DIR" in capsys.readouterr().err


def test_results_table_and_parquet_hold_every_row(tmp_path: Path) -> None:
    from dexik.study.results import Results, read_csv, write_parquet

    res = Results(tmp_path, ["simulation.dt"])
    res.add({"case": "a", "status": "ok", "simulation.dt": 0.1, "steps": 3, "pose_error.max": 1e-3})
    res.add({"case": "b", "status": "error", "simulation.dt": 0.2, "error": "boom"})
    res.write_table(["b", "a", "missing"], force=True)
    res.close()
    rows = read_csv(tmp_path / "results.csv")
    assert [r["case"] for r in rows] == ["b", "a"]
    assert rows[1]["steps"] == 3 and rows[0]["steps"] is None and rows[0]["error"] == "boom"
    again = Results(tmp_path, ["simulation.dt"])  # the journal reloads
    again.close()
    assert again.rows.keys() == {"a", "b"}
    pq = pytest.importorskip("pyarrow.parquet")
    write_parquet(tmp_path / "r.parquet", [res.rows["a"], res.rows["b"]], ["simulation.dt"])
    table = pq.read_table(tmp_path / "r.parquet").to_pylist()
    assert [r["case"] for r in table] == ["a", "b"] and table[0]["pose_error.max"] == 1e-3
