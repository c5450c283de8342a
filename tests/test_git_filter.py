"""Outputs that JupyterLab saves into a notebook never reach git (`.gitattributes`, `make lab`)."""
import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
def _clean_filter() -> str:
    """The clean command git runs on a notebook, as `make git-filter` configured it."""
    r = subprocess.run(["git", "config", "filter.nbstripout.clean"], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("the notebook filter is not configured here (make git-filter does it)")
    return r.stdout.strip()


def _as_saved_by_jupyterlab(text: str) -> str:
    """The notebook as JupyterLab saves it after a run: outputs, counts, widget state."""
    nb = json.loads(text)
    for n, cell in enumerate(c for c in nb["cells"] if c["cell_type"] == "code"):
        cell["execution_count"] = n + 1
        cell["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["42\n"]},
                           {"output_type": "execute_result", "execution_count": n + 1,
                            "metadata": {}, "data": {"text/plain": ["0.5"]}}]
    nb["metadata"]["widgets"] = {"application/vnd.jupyter.widget-state+json": {"state": {}}}
    nb["metadata"]["language_info"].update({
        "codemirror_mode": {"name": "ipython", "version": 3}, "file_extension": ".py",
        "mimetype": "text/x-python", "nbconvert_exporter": "python",
        "pygments_lexer": "ipython3", "version": "3.11.7"})
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_filter_is_named_for_notebooks(path):
    r = subprocess.run(["git", "check-attr", "filter", str(path.relative_to(ROOT))], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    assert r.stdout.strip().endswith("filter: nbstripout"), r.stdout


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_filter_gives_back_the_committed_notebook(path):
    committed = path.read_text(encoding="utf-8")
    saved = _as_saved_by_jupyterlab(committed)
    assert saved != committed
    cleaned = subprocess.run(_clean_filter(), shell=True, cwd=ROOT, input=saved,
                             capture_output=True, text=True, check=True).stdout
    assert cleaned == committed, "the filter does not give back the committed notebook"
