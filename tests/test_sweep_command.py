"""``handson-lab sweep`` writes a log in the original format that the original fit reproduces."""

import numpy as np
import pytest
from scipy.io import loadmat

from handson_lab.cli import main
from handson_lab.measure.sine import bode_gains


def test_sweep_command_writes_a_log_whose_vgain_the_original_fit_reproduces(tmp_path, capsys):
    assert main(["sweep", "--amplitude", "2", "--out", str(tmp_path)]) == 0
    path = tmp_path / "BW_2_-3.mat"
    assert path.exists() and "wrote" in capsys.readouterr().out
    m = loadmat(path)
    t, f, vgain = m["t_all"].ravel(), m["f_all"].ravel(), m["vgain"].ravel()
    assert vgain.shape == (24,) and t.size >= 4800
    # the original protocol's fit, done here from the file's samples alone: samples 51-200 of
    # each 200-sample trial, a*sin(b*t + c) with the frequency free and no offset, vgain = a/A
    again, _ = bode_gains(t, f, 2.0, -3.0, n_trials=24)
    assert np.max(np.abs(20 * np.log10(again) - 20 * np.log10(vgain))) < 0.01
    # quantized as the host logs it: steps of 0.085 N
    steps = np.diff(np.unique(np.round(f[:4800] / 0.085, 6)))
    assert np.allclose(steps, np.round(steps))


def test_sweep_command_rejects_bad_input(tmp_path):
    with pytest.raises(SystemExit):
        main(["sweep", "--amplitude", "-1", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["sweep", "--amplitude", "1", "--preset", "module7", "--out", str(tmp_path)])
