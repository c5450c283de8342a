import json
import math
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from handson_lab import answers


@pytest.fixture(autouse=True)
def fresh(monkeypatch):
    monkeypatch.delenv(answers.ANSWERS_ENV, raising=False)
    answers.clear()
    yield
    answers.clear()


def test_record_encodes_inf_complex_and_lists(tmp_path, capsys):
    answers.record("m1.a", math.inf, unit="V/rad", note="none")
    answers.record("m1.b", [1, -2.5, complex(-1, 2)], unit="rad/s")
    answers.record("m1.c", 3.0, unit="s", exercise="pre-lab 4")
    got = {a.key: a for a in answers.recorded()}
    assert got["m1.a"].value == "inf" and got["m1.b"].value[2] == {"re": -1.0, "im": 2.0}
    assert got["m1.c"].exercise == "pre-lab 4" and got["m1.a"].exercise == "Module 1"
    assert "m1.a = ∞ V/rad" in capsys.readouterr().out
    paths = answers.write_key(answers.recorded(), tmp_path)
    back = answers.load_key(paths["json"])
    assert back == {"m1.a": math.inf, "m1.b": [1, -2.5, complex(-1, 2)], "m1.c": 3.0}
    md = paths["md"].read_text()
    assert "| `m1.c` | pre-lab 4 | 3 | s |" in md
    csv = paths["csv"].read_text().splitlines()
    assert csv[0] == "key,exercise,value,unit,note" and len(csv) == 4


@pytest.mark.parametrize("key, value, unit, match", [
    ("x.a", 1.0, "s", "must look like"), ("m1", 1.0, "s", "must look like"),
    ("m1.a", float("nan"), "s", "NaN"), ("m1.a", "text", "s", "cannot record"),
    ("m1.a", 1.0, "", "unit"), ("m1.a", True, "s", "bool")])
def test_bad_records_name_the_key(key, value, unit, match):
    with pytest.raises(ValueError, match=match):
        answers.record(key, value, unit=unit)


def test_rerecording_replaces_and_missing_keys():
    answers.record("m1.J_eq", 1.0, unit="kg*m^2")
    answers.record("m1.J_eq", 2.0, unit="kg*m^2")
    assert [a.value for a in answers.recorded()] == [2.0]
    missing = answers.missing_keys(answers.recorded(), ["m1"])
    assert "m1.J_eq" not in missing and "m1.pd.Kp" in missing


def _tiny_notebook(path: Path, body: str):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(body)])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)


def test_key_command_executes_notebooks_and_writes_the_key(tmp_path):
    nb = tmp_path / "09_demo.ipynb"
    _tiny_notebook(nb, "from handson_lab.answers import record\n"
                       "record('m1.x', 2.5, unit='s', note='demo', exercise='pre-lab 1')\n"
                       "record('m1.y', float('inf'), unit='V/rad')")
    before = nb.read_bytes()
    out = tmp_path / "key"
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key", str(nb), "--out",
                        str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "answer-key.json").read_text())
    assert [d["key"] for d in data] == ["m1.x", "m1.y"]
    assert data[0] == {"key": "m1.x", "value": 2.5, "unit": "s", "note": "demo",
                       "exercise": "pre-lab 1"}
    assert (out / "answer-key.md").exists() and (out / "answer-key.csv").exists()
    assert nb.read_bytes() == before  # the notebook on disk is never written


def test_key_command_reports_missing_expected_keys(tmp_path):
    nb = tmp_path / "01_partial.ipynb"
    _tiny_notebook(nb, "from handson_lab.answers import record\n"
                       "record('m1.J_eq', 1.0, unit='kg*m^2')")
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key", str(nb), "--out",
                        str(tmp_path / "k")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "m1.pd.Kp" in r.stderr


def test_key_command_fails_on_a_failing_notebook(tmp_path):
    nb = tmp_path / "01_broken.ipynb"
    _tiny_notebook(nb, "raise RuntimeError('broken derivation')")
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key", str(nb), "--out",
                        str(tmp_path / "k")], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "broken derivation" in (r.stderr + r.stdout)
