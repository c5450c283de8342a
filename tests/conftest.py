import fcntl
import json
import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("HANDSON_LAB_HEADLESS", "1")


@pytest.fixture
def fresh_answers(monkeypatch):
    """No recorded answers before or after the test, and no answers file named."""
    from handson_lab import answers

    monkeypatch.delenv(answers.ANSWERS_ENV, raising=False)
    answers.clear()
    yield
    answers.clear()


@pytest.fixture(scope="session")
def run_once(tmp_path_factory):
    """``run_once(name, make)``: ``make(folder)`` runs once for the whole test run, whichever
    xdist worker asks first (the others wait on a lock); every caller gets ``(folder, result)``,
    ``result`` being ``make``'s JSON-ready return value. For costly set-ups such as executing
    every notebook."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent

    def run(name, make):
        folder = root / name
        with open(root / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            done = root / f"{name}.json"
            if not done.exists():
                folder.mkdir(exist_ok=True)
                done.write_text(json.dumps(make(folder)))
        return folder, json.loads(done.read_text())

    return run


@pytest.fixture(scope="session")
def course_key(run_once):
    """``handson-lab key`` over every solution notebook, once for the whole test run (one
    xdist worker runs it, the others wait): ``{"returncode", "stdout", "stderr", "folder"}``,
    the folder holding ``answer-key.*`` and ``executed/<notebook>``, each notebook as it ran
    (the tests that need a solution's outputs read them there instead of running it again)."""
    import subprocess
    import sys
    from pathlib import Path

    notebooks = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9]*.ipynb"))

    def make_key(out):
        r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "key",
                            *map(str, notebooks), "--out", str(out),
                            "--executed", str(out / "executed")],
                           # six notebooks one after another: minutes alone, but up to half an
                           # hour on a machine that runs other suites beside this one
                           capture_output=True, text=True, timeout=2400)
        return {"returncode": r.returncode, "stdout": r.stdout, "stderr": r.stderr}

    folder, info = run_once("course-key", make_key)
    return {**info, "folder": folder}


def stub_messages(source: str) -> list[str]:
    """The messages of the stubs' ``raise NotImplementedError(...)`` in a cell of a student
    edition (for the tests that check what an unsolved edition says)."""
    from handson_lab import markup

    found = []
    for node in markup.parse_code(source).body:
        exc = getattr(node, "exc", None)
        if exc is not None and getattr(exc.func, "id", "") == "NotImplementedError":
            found.append(exc.args[0].value)
    return found


def solution_key(solution, out):
    """The answer key of a solution notebook, made by running its code cells here (no kernel):
    the path of its ``answer-key.json`` in ``out``."""
    from handson_lab import answers, markup

    answers.clear()
    ns = {"__name__": "__main__"}
    for cell in solution.cells:
        if cell.cell_type == "code":
            exec(cell.source, ns)
    paths = answers.write_key(answers.recorded(), out, markup.prose_answers(solution))
    answers.clear()
    return paths["json"]
