"""The report a student hands in (``handson-lab report``), read back as its reader sees it.

For each module, the solution notebook as the answer key's run saved it (conftest's
``course_key``, shared with the key's tests) and a half-solved edition (the student edition with
every other exercise filled back from the solution), run here and saved with its outputs as a
student saves it, are reported as PDF; the PDF's text (poppler's ``pdftotext``) and images
(``pdfimages``) are checked against the notebook. Under pytest-xdist each module's runs happen
once, on whichever worker asks first. The instructor's side (grade the same file, append the
feedback) and the refusals run on the small fixture notebook.
"""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from handson_lab import report, student
from handson_lab.markup import exercise_of, nbgrader_meta
from handson_lab.sandbox import Limits

from conftest import solution_key

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
FIXTURE = Path(__file__).parent / "fixtures" / "fixture_motor.ipynb"
SOLVER, STUDENT = "Ada Lovelace", "Grace Hopper"
#: The runs' limits: what the report shows of a cell over the grader's limit is tested on its
#: own; here a busy machine must not make a solution's cell time out.
LIMITS = Limits(cell_timeout=900, notebook_timeout=3600)
#: What no report may show: the library's plumbing and the edition's placeholders.
PLUMBING = ["record(", "record_tf(", student.TEXT_STUB, "YOUR CODE HERE", "BEGIN SOLUTION",
            "END SOLUTION", "unsolved(", "not computed yet", "raise NotImplementedError",
            "Traceback", "Run this cell"]


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "handson_lab.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def pdf_text(path: Path) -> str:
    """The PDF's text with its whitespace made single spaces (lines wrap where the page does)."""
    text = subprocess.run(["pdftotext", "-enc", "UTF-8", str(path), "-"], capture_output=True,
                          text=True, check=True).stdout
    return " ".join(text.split())


def pdf_images(path: Path) -> int:
    """Images drawn in the PDF (poppler's list; masks are not images of their own)."""
    listing = subprocess.run(["pdfimages", "-list", str(path)], capture_output=True, text=True,
                             check=True).stdout.splitlines()[2:]
    return sum(1 for line in listing if line.split()[2] == "image")


def labels(nb) -> list[str]:
    """The exercises of a solution notebook, in its (the handout's) order."""
    return list(dict.fromkeys(exercise_of(nbgrader_meta(c)["grade_id"])[1] for c in nb.cells
                              if nbgrader_meta(c).get("grade_id")))


def _make(path: Path, executed: Path, folder: Path) -> dict:
    """Run the half-solved edition of ``path`` once, save it and the solution as the key's run
    left it (``executed``) with their outputs, and report each as PDF."""
    solution = nbformat.read(path, as_version=4)
    exercises = labels(solution)
    filled = exercises[::2]
    half = student.fill_in(student.student_edition(solution, source_name=path.name), solution,
                           filled)
    done = {}
    for kind, nb, name in (("solution", None, SOLVER), ("half", half, None)):
        ran = (nbformat.read(executed, as_version=4) if nb is None
               else report.execute(nb, path.parent, LIMITS))
        if name:
            ran.metadata["authors"] = [{"name": name}]  # the report reads it from there
        saved = folder / kind / path.name
        saved.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(ran, saved)
        r = cli("report", saved, "--date", "2026-12-22",
                *(["--name", STUDENT] if name is None else []))
        done[kind] = {"returncode": r.returncode, "stdout": r.stdout, "stderr": r.stderr,
                      "notebook": str(saved), "pdf": str(saved.with_name(f"{path.stem}-report.pdf"))}
    return {"exercises": exercises, "filled": filled, **done}


@pytest.fixture(scope="module", params=NOTEBOOKS, ids=lambda p: p.name[:2])
def made(request, run_once, course_key):
    path = request.param
    assert course_key["returncode"] == 0, course_key["stdout"] + course_key["stderr"]
    executed = course_key["folder"] / "executed" / path.name
    _, info = run_once(f"report-{path.stem}", lambda folder: _make(path, executed, folder))
    for kind in ("solution", "half"):
        assert info[kind]["returncode"] == 0, info[kind]["stdout"] + info[kind]["stderr"]
    return info


def _headings(nb) -> list[str]:
    """The report's section headings as the PDF writes them: up to the first formula."""
    return [" ".join(h[3:].split("$")[0].split())[:48].rstrip() for h, _ in report.sections(nb)]


@pytest.mark.parametrize("kind", ["solution", "half"])
def test_the_report_holds_the_exercises_in_order_the_name_and_every_figure(made, kind):
    info = made[kind]
    nb = nbformat.read(info["notebook"], as_version=4)
    text = pdf_text(Path(info["pdf"]))
    # pdftotext joins a word the page broke at its hyphen: compare without spaces or hyphens
    flat = re.sub(r"[\s-]", "", text)
    at = flat.index("Notanswered:")  # after the title block
    for heading in _headings(nb):
        found = flat.find(re.sub(r"[\s-]", "", heading), at)
        assert found > at, f"{heading!r} missing or out of order"
        at = found
    assert (SOLVER if kind == "solution" else STUDENT) in text
    assert "2026-12-22" in text
    for thing in PLUMBING:
        assert thing not in text, thing
    # every figure of the report's sections, counted in the notebook, is drawn in the PDF
    expected = sum(1 for _, cells in report.sections(nb) for i in cells
                   for out in nb.cells[i].get("outputs", [])
                   if {"image/png", "image/jpeg"} & set(out.get("data", {}))
                   or "<img" in "".join(out.get("data", {}).get("text/html", "")))
    assert expected == report.figures(report.report_notebook(nb, name="x", date="y"))
    assert pdf_images(Path(info["pdf"])) == expected
    assert f"{expected} figure(s)" in info["stdout"]


def test_each_exercise_of_the_handout_has_a_section(made):
    nb = nbformat.read(made["solution"]["notebook"], as_version=4)
    kept = {i for _, cells in report.sections(nb) for i in cells}
    marked = [i for i, c in enumerate(nb.cells) if nbgrader_meta(c).get("grade_id")]
    assert set(marked) <= kept  # the student's work is all in the report


def test_the_solution_is_all_answered_and_the_half_solved_names_what_is_not(made):
    assert "not answered: none" in made["solution"]["stdout"]
    sol = pdf_text(Path(made["solution"]["pdf"]))
    assert "Not answered: none" in sol and ": not answered" not in sol
    half = pdf_text(Path(made["half"]["pdf"]))
    todo = [e for e in made["exercises"] if e not in made["filled"]]
    title = half[half.index("Not answered:"):half.index(_headings(
        nbformat.read(made["half"]["notebook"], as_version=4))[0])]
    for exercise in todo:
        assert f"{exercise[:1].upper() + exercise[1:]}: not answered" in half, exercise
        assert exercise in made["half"]["stdout"] and exercise in title
    for exercise in made["filled"]:
        assert f"{exercise[:1].upper() + exercise[1:]}: not answered" not in half, exercise


# --- the instructor's side and the command's refusals, on the fixture notebook ---------------

@pytest.fixture(scope="module")
def graded_fixture(tmp_path_factory):
    """The fixture's half-solved edition, run and saved as a student saves it, then graded."""
    work = tmp_path_factory.mktemp("report-fixture")
    solution = nbformat.read(FIXTURE, as_version=4)
    filled = ["pre-lab 1", "pre-lab 3"]
    half = student.fill_in(student.student_edition(solution, source_name=FIXTURE.name),
                           solution, filled)
    ran = report.execute(half, FIXTURE.parent)
    ran.metadata["authors"] = [{"name": STUDENT}]
    saved = work / "submissions" / FIXTURE.name
    saved.parent.mkdir()
    nbformat.write(ran, saved)
    key = solution_key(solution, work / "key")
    r = cli("grade", saved, "--key", key, "--out", work / "grades")
    return {"work": work, "saved": saved, "grade": r, "bytes": saved.read_bytes()}


def test_grade_takes_the_reports_source_notebook_outputs_and_all(graded_fixture):
    r = graded_fixture["grade"]
    assert r.returncode == 0, r.stdout + r.stderr
    rows = (graded_fixture["work"] / "grades" / "grades.csv").read_text()
    assert re.search(r"m6\.fixture\.J_eq,pre-lab 1,[^\n]*,right,", rows), rows
    assert re.search(r"m6\.fixture\.pole,pre-lab 2,[^\n]*,missing,", rows), rows


def test_the_feedback_is_appended_and_the_notebook_left_as_it_was(graded_fixture):
    saved = graded_fixture["saved"]
    feedback = graded_fixture["work"] / "grades" / "feedback" / f"{saved.stem}.md"
    out = graded_fixture["work"] / "reports"
    r = cli("report", saved, "--with-feedback", feedback, "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr
    text = pdf_text(out / f"{saved.stem}-report.pdf")
    assert saved.read_bytes() == graded_fixture["bytes"]
    assert text.index("Pre-lab 1") < text.index("Feedback from the grader")
    assert "m6.fixture.J_eq" in text and STUDENT in text
    assert "Pre-lab 2: not answered" in text
    again = cli("report", saved, "--out", out)
    assert again.returncode == 1 and "--force" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1


def _page_mm(pdf: Path) -> tuple[float, float]:
    """The first page's width and height, mm (poppler's ``pdfinfo`` gives points, 1/72 in)."""
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True,
                          check=True).stdout
    w, h = re.search(r"Page size:\s+([\d.]+) x ([\d.]+) pts", info).groups()
    return float(w) * 25.4 / 72, float(h) * 25.4 / 72


#: The papers' sizes, mm: A4 by ISO 216, US Letter 8.5 by 11 in.
PAPER_MM = {"a4": (210, 297), "letter": (215.9, 279.4)}


def test_the_paper_is_the_locales_unless_one_is_asked_for(tmp_path):
    # the locale's: glibc's own data for a Letter and an A4 country, compiled here (LOCPATH)
    for name, paper in (("en_US", "letter"), ("de_DE", "a4")):
        subprocess.run(["localedef", "-i", name, "-f", "UTF-8", str(tmp_path / f"{name}.UTF-8")],
                       check=True, capture_output=True)
        r = subprocess.run([sys.executable, "-c", "from handson_lab.report import default_paper;"
                            " print(default_paper())"], capture_output=True, text=True,
                           env={**os.environ, "LOCPATH": str(tmp_path), "LC_ALL": f"{name}.UTF-8"})
        assert r.stdout.strip() == paper, (name, r.stdout, r.stderr)
    # the report: on this machine's locale's paper, or on the one asked for
    default = report.default_paper()
    other = next(p for p in report.PAPERS if p != default)
    for args, paper in (([], default), (["--paper", other], other)):
        r = cli("report", FIXTURE, "--name", STUDENT, *args, "--out", tmp_path / paper)
        assert r.returncode == 0 and f"({report.PAPERS[paper][0]})" in r.stdout, r.stderr
        assert _page_mm(tmp_path / paper / f"{FIXTURE.stem}-report.pdf") == pytest.approx(
            PAPER_MM[paper], abs=0.5)


def test_execute_runs_every_cell_and_shows_each_failure_in_one_line(tmp_path):
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("# Module 6 — A test\n\n## Pre-lab 1 — Three cells"),
        nbformat.v4.new_code_cell("print('first')\n1 / 0"),
        nbformat.v4.new_code_cell("import time\ntime.sleep(30)"),
        nbformat.v4.new_code_cell("print('still ran')"),
    ])
    path = tmp_path / "06_test.ipynb"
    nbformat.write(nb, path)
    before = path.read_bytes()
    r = cli("report", path, "--execute", "--timeout", "2", "--name", STUDENT,
            "--format", "html")
    assert r.returncode == 0, r.stdout + r.stderr
    page = (tmp_path / "06_test-report.html").read_text()
    assert "The cell failed: ZeroDivisionError: division by zero" in page
    assert "The cell failed: Timeout: the cell ran over its time limit (2 s)" in page
    assert "still ran" in page and "Traceback" not in page
    assert path.read_bytes() == before


def test_an_animation_shows_as_its_first_frame(tmp_path):
    import base64
    import io

    import matplotlib.image
    from matplotlib.animation import FuncAnimation
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=(2, 1), dpi=50)
    colours = ["red", "blue", "green"]
    canvas = fig.add_artist(Rectangle((0, 0), 1, 1, transform=fig.transFigure))

    def draw(k):  # the whole figure in the frame's colour
        canvas.set_color(colours[k])
        return [canvas]

    player = FuncAnimation(fig, draw, frames=len(colours)).to_jshtml()
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("# Module 5 — A test\n\n## Lab 1 — In motion"),
        nbformat.v4.new_code_cell("HTML(anim.to_jshtml())", outputs=[nbformat.v4.new_output(
            "execute_result", data={"text/html": player, "text/plain": "<HTML>"},
            execution_count=1)])])
    doc = report.report_notebook(nb, name=STUDENT, date="2026-12-22")
    assert report.figures(doc) == 1
    page = report.render(doc, "html").decode()
    assert "anim-controls" not in page and "An animation (3 frames): its first frame" in page
    src = re.search(r'<img [^>]*src="data:image/png;base64,([^"]+)"', page).group(1)
    pixels = matplotlib.image.imread(io.BytesIO(base64.b64decode(src)), format="png")
    assert pixels[pixels.shape[0] // 2, pixels.shape[1] // 2][:3].tolist() == [1.0, 0.0, 0.0]


@pytest.mark.parametrize("args, culprit", [
    (["--date", "today"], "--name"),  # the fixture names no author
    (["--name", STUDENT, "--with-feedback", "no-such.md"], "--with-feedback"),
    (["--name", STUDENT, "--timeout", "0"], "cell_timeout"),
    (["--name", STUDENT, "--format", "docx"], "--format"),
    (["--name", STUDENT, "--paper", "a5"], "--paper"),
])
def test_a_bad_argument_ends_in_one_line_naming_it(tmp_path, args, culprit):
    r = cli("report", FIXTURE, "--out", tmp_path, *args)
    assert r.returncode == 2 and culprit in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


def test_a_missing_notebook_is_named(tmp_path):
    r = cli("report", tmp_path / "none.ipynb", "--name", STUDENT)
    assert r.returncode == 2 and "none.ipynb" in r.stderr and "Traceback" not in r.stderr
