"""The key command, run on the real solution notebooks, writes every key the issues list."""
import json
import subprocess
import sys
from pathlib import Path

import nbformat

from handson_lab import student
from handson_lab.answers import EXPECTED_KEYS, read_key

ROOT = Path(__file__).resolve().parents[1]


def test_answer_key_of_every_module(tmp_path):
    notebooks = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
    assert [nb.name[:2] for nb in notebooks] == ["01", "02", "03"]
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key", *map(str, notebooks),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((tmp_path / "answer-key.json").read_text())
    data = {d["key"]: d for d in doc["answers"]}
    for module in ("m1", "m2", "m3"):
        assert set(EXPECTED_KEYS[module]) <= set(data), module
    assert data["m1.p.Kp_limit_reduced"]["value"] == "inf"
    assert abs(data["m1.pd.bandwidth"]["value"] - 15.0) <= 0.3
    assert data["m1.pd.Kp"]["value"] > 0 and data["m1.pd.Kd"]["value"] > 0
    assert data["m2.collocated.Kp_limit"]["value"] == "inf"
    assert 0 < data["m3.lab.kfc_estimated"]["value"] < 2 * data["m3.lab.kfc_analytic"]["value"]
    assert all(d["unit"] and d["exercise"] for d in data.values())
    assert "stderr:" not in r.stderr, "a notebook printed warnings: " + r.stderr
    md = (tmp_path / "answer-key.md").read_text()
    assert all(f"`{k}`" in md for k in data)
    # the student edition of every notebook shows no value of its module's key (issue 13)
    key = read_key(tmp_path / "answer-key.json")[0]
    for path in notebooks:
        edition = student.student_edition(nbformat.read(path, as_version=4),
                                          source_name=path.name)
        module = f"m{path.name[1]}"
        assert student.find_leaks(edition, [a for a in key if a.module == module]) == [], path
