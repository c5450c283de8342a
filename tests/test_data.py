import numpy as np

from repo_scripts import REPO, load_script

DATA = REPO / "data"


def test_bode_example_is_what_its_script_makes(tmp_path):
    mod = load_script("data/make_bode_example.py")
    mod.write(tmp_path / "bode.csv")
    assert (tmp_path / "bode.csv").read_text() == (DATA / "bode_example.csv").read_text()
    rows = np.loadtxt(DATA / "bode_example.csv", delimiter=",")
    assert rows.shape == (41, 3) and np.all(np.diff(rows[:, 0]) > 0)
