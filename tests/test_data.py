import importlib.util
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data"


def test_bode_example_is_what_its_script_makes(tmp_path):
    spec = importlib.util.spec_from_file_location("make_bode_example",
                                                  DATA / "make_bode_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.write(tmp_path / "bode.csv")
    assert (tmp_path / "bode.csv").read_text() == (DATA / "bode_example.csv").read_text()
    rows = np.loadtxt(DATA / "bode_example.csv", delimiter=",")
    assert rows.shape == (41, 3) and np.all(np.diff(rows[:, 0]) > 0)
