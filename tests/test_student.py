"""The student edition: markup rules, stubs, placeholders between exercises, no key values.

These tests run the fixture notebook's code in this process (no kernel): ``tests/fixtures/
fixture_motor.ipynb`` is shaped like a module, with four exercises, two of them needing the
first's result, accepted alternative readings, an infinite answer, a given value and a prose
answer. ``tests/test_grading.py`` runs the same notebooks in kernels.
"""
import ast
import copy
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest

from handson_lab import answers, markup, student
from handson_lab.student import edition as edition_module
from handson_lab.markup import MarkupError
from handson_lab.student import Unsolved

FIXTURE = Path(__file__).parent / "fixtures" / "fixture_motor.ipynb"


pytestmark = pytest.mark.usefixtures("fresh_answers")


@pytest.fixture
def solution():
    return nbformat.read(FIXTURE, as_version=4)


def run_in_process(nb):
    """Execute the code cells of ``nb`` in one namespace: ``({cell: error}, {key: value})``."""
    answers.clear()
    ns, errors = {"__name__": "__main__"}, {}
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            try:
                exec(compile(cell.source, f"cell {i}", "exec"), ns)
            except Exception as exc:  # what a kernel shows for the cell
                errors[i] = exc
    return errors, {a.key: a.value for a in answers.recorded()}


@pytest.fixture
def key(solution):
    """The fixture's answer key, as the key command would make it."""
    errors, _ = run_in_process(solution)
    assert not errors, errors
    return answers.recorded()


def test_the_fixture_is_well_marked(solution):
    assert markup.check_markup(solution, "m6") == []
    assert markup.check_markup(solution, "m1")  # grade ids of another module


def test_markup_follows_nbgrader_cell_metadata_schema_v3(solution):
    """nbgrader's rules (nbgraderformat/v3.json and its validator), checked independently."""
    ids = []
    for cell in solution.cells:
        meta = cell.metadata.get("nbgrader")
        regions = [line for line in cell.source.split("\n")
                   if line.strip() in ("### BEGIN SOLUTION", "### END SOLUTION")]
        if meta is None:
            assert not regions, "nbgrader refuses solution regions outside solution cells"
            continue
        assert set(meta) <= {"schema_version", "grade", "locked", "solution", "task",
                             "grade_id", "points", "checksum", "cell_type"}
        assert meta["schema_version"] == 3
        assert all(isinstance(meta[k], bool) for k in ("grade", "locked", "solution"))
        assert re.fullmatch(r"[a-zA-Z0-9_\-]+", meta["grade_id"])
        ids.append(meta["grade_id"])
        if meta["grade"]:
            assert isinstance(meta["points"], (int, float)) and meta["points"] >= 0
        if cell.cell_type == "markdown":
            assert meta["grade"] == meta["solution"]
    assert len(ids) == len(set(ids)) == 5


@pytest.mark.parametrize("edit, message", [
    (lambda nb: nb.cells[3].update(source=nb.cells[3].source.replace(
        "### END SOLUTION\n", "")), "has no '### END SOLUTION'"),
    (lambda nb: nb.cells[3].update(source="### BEGIN SOLUTION\n" + nb.cells[3].source),
     "nested"),
    (lambda nb: nb.cells[3].update(source=nb.cells[3].source.replace(
        "### END SOLUTION\n", "") + "\n### END SOLUTION"), "record(...) inside a solution region"),
    (lambda nb: nb.cells[3].metadata.pop("nbgrader"), "without nbgrader solution metadata"),
    (lambda nb: nb.cells[5].metadata["nbgrader"].update(grade_id="m6-prelab-1"), "used twice"),
    (lambda nb: nb.cells[5].metadata["nbgrader"].update(grade_id="prelab2"), "is not like"),
    (lambda nb: nb.cells[10].metadata["nbgrader"].update(solution=False),
     "needs both solution and grade"),
    (lambda nb: nb.cells[10].metadata["nbgrader"].pop("points"), "has no points"),
    (lambda nb: nb.cells[5].update(source=nb.cells[5].source.replace(
        "pole = -a\n", "pole = -(a\n")), "not whole Python statements"),
])
def test_markup_problems_name_the_cell(solution, edit, message):
    edit(solution)
    problems = markup.check_markup(solution)
    assert any(message in p for p in problems), problems
    with pytest.raises(MarkupError, match=re.escape(message)):
        student.student_edition(solution)


def test_exercise_of_grade_ids():
    assert markup.exercise_of("m1-prelab-3") == ("m1", "pre-lab 3")
    assert markup.exercise_of("m2-lab-2-check") == ("m2", "lab 2")
    with pytest.raises(MarkupError):
        markup.exercise_of("m1-prelab")


def test_student_edition_hides_the_solution_and_keeps_the_rest(solution):
    edition = student.student_edition(solution, source_name=FIXTURE.name)
    text = "\n".join(c.source for c in edition.cells)
    for cell in solution.cells:
        for r in markup.regions(cell) if cell.metadata.get("nbgrader") else []:
            for line in r.body.split("\n"):
                assert line.strip().startswith("#") or line not in text, line
    assert "BEGIN SOLUTION" not in text and "both closed-loop poles" not in text
    # the question, set-up and record lines stay; the grading arguments go
    assert "w_target = 15.0" in text and "## Pre-lab 4" in text
    assert text.count("record(") == sum(c.source.count("record(") for c in solution.cells)
    for arg in answers.GRADING_ARGUMENTS:
        assert f"{arg}=" not in text, arg
    assert "gearhead output" not in text  # the accepted readings are the key's, not the task's
    # stubs say what to do, per exercise
    for ex in ("pre-lab 1", "pre-lab 2", "pre-lab 3", "pre-lab 4"):
        assert re.search(rf"raise NotImplementedError\(\s*'{ex}: ", text), ex
    assert "define J_eq)" in text and "**pre-lab 3** — YOUR ANSWER HERE" in text
    assert max(len(line) for line in text.split("\n")) <= student.WIDTH
    # one cell after the set-up binds the placeholders, by the exercises to do first
    placeholders = edition.cells[2]
    assert placeholders.metadata["handson_lab"] == {"placeholders": True}
    assert placeholders.source.startswith("# Student edition. Until you have done an exercise")
    note = " ".join(line[2:] for line in placeholders.source.split("\n") if line[:2] == "# ")
    assert '("J_eq is not computed yet: do pre-lab 1 first")' in note
    assert placeholders.source.endswith(
        "unsolved('pre-lab 1', 'J_eq', into=globals())\n"
        "unsolved('pre-lab 2', 'a pole', into=globals())\n"
        "unsolved('pre-lab 3', 'tau_e Kp_limit', into=globals())\n"
        "unsolved('pre-lab 4', 'Kd Kp bandwidth', into=globals())")
    assert "unsolved" not in edition.cells[4].source  # the stubs only say what to do
    # what a later exercise needs is said where it is needed
    assert edition.cells[6].source.startswith("# Needs the results of pre-lab 1 (J_eq)")
    assert edition.cells[13].source.startswith(
        "# Needs the results of pre-lab 1 (J_eq); pre-lab 2 (a)")
    assert "Needs" not in edition.cells[9].source  # pre-lab 3 needs nothing earlier
    # nothing executed, nothing else in the metadata
    assert all(c.get("outputs", []) == [] and c.get("execution_count") is None
               for c in edition.cells if c.cell_type == "code")
    assert edition.metadata["handson_lab"] == {"edition": "student", "module": "m6",
                                               "source": FIXTURE.name}
    assert set(edition.metadata) == {"kernelspec", "language_info", "handson_lab"}
    nbformat.validate(edition)
    assert nbformat.read(FIXTURE, as_version=4) == solution  # the solution is unchanged


def test_unsolved_edition_fails_cell_by_cell_naming_the_exercise(solution, key):
    edition = student.student_edition(solution)
    errors, recorded = run_in_process(edition)
    assert recorded == {}  # records nothing, so nothing wrong
    assert set(errors) == {4, 6, 7, 9, 13}
    assert all(isinstance(e, NotImplementedError) for e in errors.values())
    assert str(errors[7]) == "pole is not computed yet: do pre-lab 2 first"
    assert str(errors[9]).startswith("pre-lab 3: L/R")


def test_an_exercise_that_does_not_need_an_unsolved_one_still_runs(solution, key):
    edition = student.student_edition(solution)
    partial = student.fill_in(edition, solution, exercises={"pre-lab 1", "pre-lab 3"})
    errors, recorded = run_in_process(partial)
    expected = {a.key: a.value for a in key}
    for k in ("m6.fixture.J_eq", "m6.fixture.tau_e", "m6.fixture.Kp_limit"):
        assert recorded[k] == expected[k]
    assert set(errors) == {6, 7, 13}
    assert "pre-lab 2" in str(errors[6]) and "pre-lab 2" in str(errors[7])
    # pre-lab 4 done by the book, pre-lab 2 not: the message says what to do first
    partial = student.fill_in(edition, solution, exercises={"pre-lab 1", "pre-lab 4"})
    errors, recorded = run_in_process(partial)
    assert str(errors[13]) == "a is not computed yet: do pre-lab 2 first"


def test_filled_in_edition_records_the_key(solution, key):
    filled = student.fill_in(student.student_edition(solution), solution)
    errors, recorded = run_in_process(filled)
    assert not errors
    assert recorded == {a.key: a.value for a in key}
    assert recorded["m6.fixture.Kp_limit"] == "inf"


def test_fill_in_notices_a_missing_stub(solution):
    edition = student.student_edition(solution)
    edition.cells[6].source = "pass"
    with pytest.raises(ValueError, match="cell 5: the stub of pre-lab 2"):
        student.fill_in(edition, solution)


def test_no_value_of_the_key_in_the_student_edition(solution, key):
    edition = student.student_edition(solution)
    assert student.find_leaks(edition, key) == []
    # given values may show: the 15 rad/s target is a parameter ("15.0" in the set-up cell)
    to_find = [answers.Answer.from_dict({**a.__dict__, "given": False}) for a in key]
    assert {leak.key for leak in student.find_leaks(edition, to_find)} == {
        "m6.fixture.bandwidth"}


@pytest.mark.parametrize("planted, key_name", [
    ("J = 1.350e-07 kg m^2", "m6.fixture.J_eq"),  # 4 figures, SI
    ("J = 1.35 gr-cm²", "m6.fixture.J_eq"),  # the handout's units
    ("the pole at −366.9 rad/s", "m6.fixture.pole"),  # sign and Unicode minus
    ("$K_d$ = 1.34·10⁻³ V·s/rad", "m6.fixture.Kd"),
    ("K_d = 1.338 \\times 10^{-3}", "m6.fixture.Kd"),
    ("Kp = 0.4908", "m6.fixture.Kp"),
    ("1.30004e-07", "m6.fixture.J_eq"),  # an accepted reading is a value of the key too
    ("0.0422 ms", "m6.fixture.tau_e"),
    ("the previous key: 0.49 V/rad", "m6.fixture.Kp"),  # two figures are a leak too
    ("K_d = 1.3e-3 V*s/rad", "m6.fixture.Kd"),
])
def test_leak_search_finds_a_planted_value(solution, key, planted, key_name):
    edition = student.student_edition(solution)
    edition.cells.append(nbformat.v4.new_markdown_cell(planted))
    found = student.find_leaks(edition, key)
    assert {leak.key for leak in found} == {key_name}
    assert {leak.where for leak in found} == {f"cell {len(edition.cells) - 1} source"}


def test_leak_search_looks_in_outputs_and_metadata(solution, key):
    edition = student.student_edition(solution)
    edition.cells[1].outputs = [nbformat.v4.new_output("stream", text="tau_e = 4.224e-05\n")]
    edition.metadata["widgets"] = {"state": {"value": 0.490797}}
    found = {(leak.key, leak.where) for leak in student.find_leaks(edition, key)}
    assert found == {("m6.fixture.tau_e", "cell 1 outputs/metadata"),
                     ("m6.fixture.Kp", "notebook metadata")}


def test_number_renderings():
    got = [(v, n) for _, v, n in student.number_renderings(
        "1.34e-3, 23,500 rad/s, 1.34·10⁻³, 2 \\cdot 10^{5}, x2 = 0.0500, 780")]
    assert got == [(1.34e-3, 3), (23500.0, 3), (1.34e-3, 3), (2e5, 1), (0.05, 3), (780.0, 2)]


def test_unsolved_placeholder_fails_on_every_use():
    x = Unsolved("G_full", "pre-lab 3")
    message = "G_full is not computed yet: do pre-lab 3 first"
    for use in (lambda: 2 * x, lambda: x + 1, lambda: float(x), lambda: f"{x:.3g}",
                lambda: np.asarray(x), lambda: np.sqrt(x), lambda: x.real, lambda: x(1),
                lambda: x[0], lambda: list(x), lambda: bool(x), lambda: x == 1,
                lambda: math.isclose(x, 1.0), lambda: answers.record("m1.x", x, unit="-")):
        with pytest.raises(NotImplementedError, match=re.escape(message)):
            use()
    assert repr(x) == "<G_full: not computed yet, do pre-lab 3 first>"
    assert not hasattr(x, "__array_interface__") and not hasattr(x, "_repr_html_")
    ns = {}
    student.unsolved("pre-lab 1", "a b", into=ns)
    assert set(ns) == {"a", "b"} and ns["a"].exercise == "pre-lab 1"
    # a library that checks types names the placeholder's type: that names the exercise
    assert isinstance(ns["a"], Unsolved) and not isinstance(ns["a"], (int, float))
    assert type(ns["b"]).__name__ == "b, not computed yet: do pre-lab 1 first"
    with pytest.raises(NotImplementedError, match="b is not computed yet: do pre-lab 1 first"):
        ns["b"] + 1


def test_grading_arguments_are_cut_from_record_calls_only():
    src = ('# θ and ω in a comment\n'
           'record("m1.x", x, unit="V/rad", exercise="pre-lab 1", note=f"θ = {x:.3g}",\n'
           '       alternatives={"other": y}, rtol=1e-3)\n'
           'other(note="kept")\n'
           'record("m1.y", [1, 2],\n'
           '       note="first", unit="s",)\n')
    out = edition_module._strip_grading_arguments(src)
    assert out == ('# θ and ω in a comment\n'
                   'record("m1.x", x, unit="V/rad", exercise="pre-lab 1")\n'
                   'other(note="kept")\n'
                   'record("m1.y", [1, 2], unit="s",)\n')
    assert edition_module._strip_grading_arguments("%matplotlib inline\nrecord('m1.z', 1, "
                                            "unit='s', points=2)") == \
        "%matplotlib inline\nrecord('m1.z', 1, unit='s')"


def test_record_tf_keeps_its_poles_but_not_their_note():
    src = ('record_tf("m1.G", G, unit="rad/V", note="theta_a/V",\n'
           '          poles="integrator and motor pole", alternatives={"b": H}, rtol=1e-3)')
    assert edition_module._strip_grading_arguments(src) == (
        'record_tf("m1.G", G, unit="rad/V",\n          poles=True)')
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "### BEGIN SOLUTION\nrecord_tf('m1.G', G, unit='-')\n### END SOLUTION",
        metadata=markup.solution_metadata("m1-prelab-1"))])
    assert any("record(...) inside a solution region" in p for p in markup.check_markup(nb))


def test_read_names_follows_python_scopes():
    def reads(src):
        return markup.read_names(ast.parse(src))

    assert reads("x = x + 1") == {"x"}
    assert reads("for k in ks:\n    late = f(k)\n    g([late[i] for i in k])") == {"ks", "f", "g"}
    assert reads("def h(r):\n    at = r + step\n    return at") == {"step"}
    assert reads("c = [k for k in range(n) if ok(k)]") == {"range", "n", "ok"}
    assert reads("record('m1.a', v, unit='s', alternatives={'b': w})") == {"record", "v"}
    assert reads("f = lambda q: q * z") == {"z"}
    assert reads("import math\ny = math.pi * r") == {"r"}


def test_exercises_text():
    assert student.exercises_text(["lab 1", "pre-lab 4", "pre-lab 3"]) == "pre-lab 3, 4 and lab 1"
    assert student.exercises_text(["pre-lab 2"]) == "pre-lab 2"
    assert student.exercises_text(["lab 2", "lab 1"]) == "lab 1 and 2"


def test_markdown_regions_and_whole_cell_answers():
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("Intro.\n### BEGIN SOLUTION\nThe answer: 42.\n"
                                      "### END SOLUTION\nMore.",
                                      metadata=markup.answer_metadata("m1-prelab-1", 1)),
        nbformat.v4.new_code_cell("# Compute x.\nx = 6 * 7\ny = x + 1",
                                  metadata=markup.solution_metadata("m1-prelab-2")),
        nbformat.v4.new_code_cell("print(y)")])
    edition = student.student_edition(nb)
    assert edition.cells[0].source == "Intro.\n**pre-lab 1** — YOUR ANSWER HERE\nMore."
    # the first code cell holds an exercise: the placeholders come just before it
    assert edition.cells[1].source.endswith("\nunsolved('pre-lab 2', 'y', into=globals())")
    assert edition.cells[2].source.startswith("# Compute x.\n# YOUR CODE HERE (pre-lab 2)")
    assert edition.cells[3].source == ("# Needs the results of pre-lab 2 (y): do it first.\n"
                                       "print(y)")
    filled = student.fill_in(edition, nb)
    assert filled.cells[2].source == "# Compute x.\nx = 6 * 7\ny = x + 1"
    assert filled.cells[0].source == "Intro.\nThe answer: 42.\nMore."


def test_prose_answers(solution):
    assert markup.prose_answers(solution) == [
        answers.ByHand("m6", "m6-prelab-3-answer", "pre-lab 3", 2.0)]


def test_student_command_writes_editions_and_checks_them_against_a_key(tmp_path, key,
                                                                       solution):
    paths = answers.write_key(key, tmp_path / "key")
    out = tmp_path / "student"
    cmd = [sys.executable, "-m", "handson_lab.cli", "student", str(FIXTURE), "--out", str(out),
           "--key", str(paths["json"])]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert nbformat.read(out / FIXTURE.name, as_version=4) == student.student_edition(
        solution, source_name=FIXTURE.name)
    leaky = copy.deepcopy(solution)
    leaky.cells[2].source += "\n\nHint: J comes out near 1.350e-7 kg·m²."
    nbformat.write(leaky, tmp_path / "leaky.ipynb")
    cmd[4] = str(tmp_path / "leaky.ipynb")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "cell 3 source shows '1.350e-7', the value of m6.fixture.J_eq" in r.stderr
    json.loads((out / "leaky.ipynb").read_text())  # written all the same, for a look


def test_student_command_replaces_no_work_unless_forced(tmp_path, capsys, solution):
    from handson_lab.cli import main

    out = tmp_path / "student"
    out.mkdir()
    work = out / FIXTURE.name
    work.write_text('{"a student\'s work": true}')
    assert main(["student", str(FIXTURE), "--out", str(out)]) == 1
    assert capsys.readouterr().err.strip() == (
        f"handson-lab student: {work} already there, not written by this run; nothing "
        "written: give --force to replace")
    assert work.read_text() == '{"a student\'s work": true}'
    assert main(["student", str(FIXTURE), "--out", str(out), "--force"]) == 0
    assert nbformat.read(work, as_version=4) == student.student_edition(
        solution, source_name=FIXTURE.name)
    # the edition never replaces its own solution, --force or not
    own = tmp_path / FIXTURE.name
    own.write_bytes(FIXTURE.read_bytes())
    with pytest.raises(SystemExit) as stop:
        main(["student", str(own), "--out", str(tmp_path), "--force"])
    assert stop.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"handson-lab: error: --out {tmp_path}: the edition of {own} would replace the "
        "notebook itself; give another folder")
    assert own.read_bytes() == FIXTURE.read_bytes()
    # a file that is not a notebook: one line naming it
    broken = tmp_path / "01_broken.ipynb"
    broken.write_text("not json")
    with pytest.raises(SystemExit):
        main(["student", str(broken), "--out", str(out)])
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[1].startswith(f"handson-lab: error: {broken}: not a readable "
                                               "notebook (")


def test_every_notebook_has_a_student_edition():
    """The real notebooks: readable markup, and an edition that keeps every record line."""
    for path in sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("0*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        assert markup.check_markup(nb, f"m{path.name[1]}") == [], path.name
        edition = student.student_edition(nb, source_name=path.name)
        assert sum(c.source.count("record(") for c in edition.cells) == sum(
            c.source.count("record(") for c in nb.cells), path.name


def test_leak_search_leaves_out_the_inputs_of_pairs():
    """A measurement recorded as (frequency, result) pairs: the frequencies are the
    protocol's (the handout's "12 Hz"), the results the answer."""
    pairs = answers.Answer.from_dict({
        "key": "m4.fixture.Z", "value": [[1.0, 0.0229], [12.0, 0.0698]],
        "unit": "[Hz, N*m*s/rad] pairs", "note": "", "exercise": "lab 1"})
    flat = answers.Answer.from_dict({
        "key": "m6.fixture.bound", "value": [1.0, 13.82, 4.0, 3.454], "unit": "N, Hz",
        "note": "", "exercise": "lab 4"})
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("At 12 Hz and 4.0 N the hand moves."),
                nbformat.v4.new_markdown_cell("|Z| = 0.0698 and f_max = 3.45 Hz")]
    found = {(leak.key, leak.text, leak.where) for leak in student.find_leaks(nb, [pairs, flat])}
    assert found == {("m4.fixture.Z", "0.0698", "cell 1 source"),
                     ("m6.fixture.bound", "3.45", "cell 1 source")}


def test_value_leak_search_runs_the_edition_and_finds_computed_answers(solution, key):
    """An unsolved edition that computes an answer in a visible line (a variable, a call's
    return value) leaks it even though no digit of it is written anywhere."""
    edition = student.student_edition(solution, source_name="fixture_motor.ipynb")
    assert student.find_value_leaks(edition, key) == []
    leaky = copy.deepcopy(edition)
    leaky.cells.insert(2, nbformat.v4.new_code_cell(
        "def reflected(*parts):\n    return sum(parts)\n\n"
        "reflected(Ja, Jg, Jp / (rg * rc) ** 2)  # a call whose value is pre-lab 1's answer\n"
        "ratio = L / R  # pre-lab 3's answer, in a variable\n"
        "grid = [0.1, 0.2, L / R]  # a short list holding it"))
    found = {(v.key, v.cell, v.what) for v in student.find_value_leaks(leaky, key)}
    assert found == {("m6.fixture.J_eq", 2, "reflected() returns"),
                     ("m6.fixture.tau_e", 2, "the variable ratio"),
                     ("m6.fixture.tau_e", 2, "the variable grid")}


def test_two_figure_leaks_leave_a_monic_denominators_one_alone():
    from types import SimpleNamespace

    den = SimpleNamespace(key="m1.G.den", value=[1.0, 366.94, 0.0], unit="-", handout_unit="",
                          alternatives=[], given=False)
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("a gain of 1.0, and a pole at 370 rad/s")]
    assert [(leak.key, leak.text) for leak in student.find_leaks(nb, [den])] == [
        ("m1.G.den", "370")]


@pytest.mark.parametrize("text, leaked", [
    ("the large force loses 24 % of its bandwidth", True),   # the key rounded to two figures
    ("a loss of about 24.", True),
    ("the voltage is limited to ±24 V", False),              # the supply, a given
    ("f steps up every 4 s over 24 trials", False),          # the protocol's count
    ("a loss of 24.5 %", True),                               # three figures: always
    ("24.5 trials", True),                                    # not a whole number
])
def test_a_whole_number_before_another_unit_is_not_the_key_rounded(text, leaked):
    key = answers.Answer(key="m6.fixture.decrease", value=24.46, unit="%", note="",
                         exercise="lab 3")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(text)])
    assert bool(student.find_leaks(nb, [key])) is leaked
