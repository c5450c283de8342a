"""The key command, run on the real Module 1 notebook, writes every key the issue lists."""
import json
import subprocess
import sys
from pathlib import Path

from handson_lab.answers import EXPECTED_KEYS

ROOT = Path(__file__).resolve().parents[1]


def test_module1_answer_key(tmp_path):
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key",
                        str(ROOT / "notebooks" / "01_motion_control.ipynb"), "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    data = {d["key"]: d for d in json.loads((tmp_path / "answer-key.json").read_text())}
    assert set(EXPECTED_KEYS["m1"]) <= set(data)
    assert data["m1.p.Kp_limit_reduced"]["value"] == "inf"
    assert abs(data["m1.pd.bandwidth"]["value"] - 15.0) <= 0.3
    assert data["m1.pd.Kp"]["value"] > 0 and data["m1.pd.Kd"]["value"] > 0
    assert all(d["unit"] for d in data.values())
    assert "stderr:" not in r.stderr, "the notebook printed warnings: " + r.stderr
