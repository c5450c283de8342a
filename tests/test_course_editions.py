"""The real solution notebooks: their answer key, their student editions, and Module 1 graded.

``handson-lab key`` runs the three notebooks once (shared by the tests here, and under
pytest-xdist by the workers, through a lock). Every module's student edition is built and
checked without a kernel: no value of the key in it, a stub for every solution region that
names its exercise, and filled back in it is the solution as a student would have written it
(the solution's code without the instructor's arguments), so it records the key. Module 1's
editions also run in kernels through the grader: unsolved, filled in, and partly filled in.
"""
import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from handson_lab import answers, grading, markup, student
from handson_lab.answers import EXPECTED_KEYS, read_key
from handson_lab.student import edition as edition_module
from conftest import stub_messages

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
MODULE_1 = ROOT / "notebooks" / "01_motion_control.ipynb"


#: Pre-lab exercises per module in the handout (Module 6 asks for no pre-lab report).
PRELAB_EXERCISES = {"m1": 6, "m2": 4, "m3": 3, "m4": 2, "m5": 2, "m6": 0}


@pytest.fixture(scope="module")
def course(course_key):
    """The key command's run over every notebook (conftest's, once for all xdist workers)."""
    info = dict(course_key)
    assert info["returncode"] == 0, info["stdout"] + info["stderr"]
    info["path"] = info["folder"] / "answer-key.json"
    info["key"], info["by_hand"] = read_key(info["path"])
    return info


def _module(path: Path) -> str:
    return f"m{path.name[1]}"


def test_answer_key_of_every_module(course):
    modules = [f"m{int(nb.name[:2])}" for nb in NOTEBOOKS]
    assert modules == sorted(EXPECTED_KEYS) and modules[:3] == ["m1", "m2", "m3"]
    doc = json.loads(course["path"].read_text())
    data = {d["key"]: d for d in doc["answers"]}
    for module in modules:
        assert set(EXPECTED_KEYS[module]) <= set(data), module
    assert data["m1.p.Kp_limit_reduced"]["value"] == "inf"
    assert abs(data["m1.pd.bandwidth"]["value"] - 15.0) <= 0.3
    assert data["m1.pd.Kp"]["value"] > 0 and data["m1.pd.Kd"]["value"] > 0
    assert data["m2.collocated.Kp_limit"]["value"] == "inf"
    assert 0 < data["m3.lab.kfc_estimated"]["value"] < 2 * data["m3.lab.kfc_analytic"]["value"]
    assert all(d["unit"] and d["exercise"] for d in data.values())
    assert "stderr:" not in course["stderr"], "a notebook printed warnings: " + course["stderr"]
    md = (course["path"].parent / "answer-key.md").read_text()
    assert all(f"`{k}`" in md for k in data)


def test_the_key_accepts_the_handouts_readings_and_knows_its_tolerances(course):
    data = {a.key: a for a in course["key"]}

    def readings(key):
        return {x["reading"] for x in data[key].alternatives}

    # a reading is accepted on every key it changes, and only there
    jg = "Jg at the gearhead output, reflected by 1/rg^2"
    bm = "b_m read as (B), the back-EMF damping only"
    assert jg in readings("m1.J_eq") and bm not in readings("m1.J_eq")
    for key in ("m1.G_full.den", "m1.G_full.poles", "m1.G_reduced.den", "m1.p.Kp_limit_full"):
        assert {jg, bm} <= readings(key), key
    assert bm in readings("m1.pd.Kp") and jg not in readings("m1.pd.Kp")  # Kp = 15 a / b0
    assert jg in readings("m1.pd.Kd") and bm not in readings("m1.pd.Kd")  # Kd = 15 / b0
    k2 = "k2 = 4000 N*m/rad / rg, the unit as printed"
    for key in ("m2.k2", "m2.G_a.den", "m2.noncollocated.Kp_limit", "m2.force.Kp_limit"):
        assert k2 in readings(key), key
    assert not readings("m2.collocated.Kp_limit")  # inf in either reading
    i3 = "I = w*t^3, as Table 2 prints it"
    for key in ("m3.I", "m3.kfc", "m3.kfc_torsional", "m3.force.Kp_limit", "m3.lab.kfc_analytic"):
        assert i3 in readings(key), key
    ratio = data["m3.I"].alternatives[0]["value"] / data["m3.I"].value
    assert ratio == pytest.approx(12)
    # given values, zeros, grid-searched gains, measurements
    assert data["m1.pd.bandwidth"].given and not data["m1.pd.Kp"].given
    assert data["m1.pd.overshoot"].atol > 0 and abs(data["m1.pd.overshoot"].value) < 0.1
    assert data["m1.lab.Kp"].factor == pytest.approx(10 ** 0.2)  # the grid's step
    assert data["m1.lab.Kd"].factor == pytest.approx(10 ** (4 / 15))
    assert data["m2.noncollocated.pd.zero"].factor == pytest.approx(10 ** (3.5 / 70))
    assert 1 < data["m1.lab.Kp_limit"].factor < 1.2
    assert 0.01 < data["m2.lab.Kp_chatter"].rtol < 0.2
    assert data["m3.lab.kfc_as_built"].points == 0


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_student_edition_shows_no_value_of_the_key(course, path, tmp_path):
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "student", str(path),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    edition = nbformat.read(tmp_path / path.name, as_version=4)
    assert student.find_leaks(edition, [a for a in course["key"]
                                        if a.module == _module(path)]) == []


#: Editions whose visible cells still compute a value of the key (the check by value of
#: ``handson-lab student --key``), strict xfails: each fails the day its edition is clean.
COMPUTES_A_KEY_VALUE: set[str] = set()


def _by_value(path):
    mark = pytest.mark.xfail(strict=True, reason="visible cells compute a key value")
    return pytest.param(path, marks=mark) if path.stem in COMPUTES_A_KEY_VALUE else path


@pytest.mark.parametrize("path", [_by_value(p) for p in NOTEBOOKS], ids=lambda p: p.stem)
def test_student_edition_computes_no_value_of_the_key(course, path, tmp_path):
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "student", str(path),
                        "--out", str(tmp_path), "--key", str(course["path"])],
                       capture_output=True, text=True, timeout=900)  # it runs the edition
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_student_edition_stubs_each_exercise_and_fills_back_to_the_solution(path):
    solution = nbformat.read(path, as_version=4)
    assert markup.check_markup(solution, _module(path)) == []
    edition = student.student_edition(solution, source_name=path.name)
    cells = [c for c in edition.cells if not edition_module._is_placeholder_cell(c)]
    assert len(cells) == len(solution.cells) == len(edition.cells) - 1
    text = "\n".join(c.source for c in edition.cells)
    assert "BEGIN SOLUTION" not in text and "END SOLUTION" not in text
    exercises = set()
    for i, (sol, ed) in enumerate(zip(solution.cells, cells)):
        meta = markup.nbgrader_meta(sol)
        if not meta:
            continue
        label = markup.exercise_of(meta["grade_id"])[1]
        exercises.add(label)
        if sol.cell_type == "markdown":
            assert ed.source == f"**{label}** — {student.TEXT_STUB}", i
            continue
        assert markup.parse_code(ed.source) is not None, i
        messages = stub_messages(ed.source)
        assert len(messages) == len(markup.regions(sol)) > 0, i
        assert all(m.startswith(f"{label}: ") for m in messages), (i, messages)
    # every pre-lab exercise of the module has something to do (pre-lab 1 of Module 1 is prose)
    assert {e for e in exercises if e.startswith("pre-lab")} == {
        f"pre-lab {n}" for n in range(1, PRELAB_EXERCISES[_module(path)] + 1)}
    # what the edition adds stays within the notebooks' line length
    added = [line for c in edition.cells if edition_module._is_placeholder_cell(c)
             for line in c.source.split("\n")]
    for c in cells:
        lines = c.source.split("\n")
        if lines[0].startswith("# Needs the results of "):
            added += lines[:1 + next(k for k, x in enumerate(lines) if x.endswith(" first."))]
        for k, line in enumerate(lines):
            if line.lstrip().startswith("# YOUR CODE HERE"):
                end = next(j for j in range(k, len(lines)) if lines[j].endswith(("')", '")')))
                added += lines[k:end + 1]
    assert added and max(map(len, added)) <= student.WIDTH
    # filled back in: the solution's code as a student's, without the instructor's arguments
    filled = student.fill_in(edition, solution)
    filled_cells = [c for c in filled.cells if not edition_module._is_placeholder_cell(c)]
    for i, (sol, back) in enumerate(zip(solution.cells, filled_cells)):
        want = markup.strip_markers(sol) if markup.nbgrader_meta(sol) else sol.source
        if sol.cell_type == "code":
            want = edition_module._strip_grading_arguments(want)
        assert _without_note(back.source) == want, f"cell {i}"


def _without_note(source: str) -> str:
    """``source`` without the "# Needs the results of ...: do it first." note at its top."""
    lines = source.split("\n")
    if not lines[0].startswith("# Needs the results of "):
        return source
    end = next(k for k, line in enumerate(lines) if line.endswith(" first."))
    return "\n".join(lines[end + 1:])


@pytest.fixture(scope="module")
def module_1_graded(course, tmp_path_factory):
    """Module 1's editions graded in kernels: unsolved, filled in, and partly filled in."""
    work = tmp_path_factory.mktemp("module-1")
    solution = nbformat.read(MODULE_1, as_version=4)
    edition = student.student_edition(solution, source_name=MODULE_1.name)
    subs = {"unsolved": edition, "filled": student.fill_in(edition, solution),
            "partial": student.fill_in(edition, solution,
                                       exercises={"pre-lab 3", "pre-lab 4", "lab 1"})}
    paths = []
    for name, nb in subs.items():
        paths.append(work / f"{name}_01_motion_control.ipynb")
        nbformat.write(nb, paths[-1])
    reports = grading.grade(paths, work / "grades", answers=course["key"],
                            by_hand=course["by_hand"], jobs=2, data_dir=ROOT / "data")
    with open(work / "grades" / "grades.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {name: r for name, r in zip(subs, reports)}, rows


def _verdicts(report):
    return {v.key: v.verdict for v in report.verdicts}


def test_module_1_filled_in_gets_full_marks(module_1_graded):
    filled = module_1_graded[0]["filled"]
    assert filled.points == filled.out_of > 0, [v for v in filled.verdicts if not v.points]
    assert set(_verdicts(filled).values()) == {"right", "by hand"}
    assert not filled.run.problems and not filled.run.stopped
    assert filled.by_hand > 0  # the prose answers, listed for the instructor


def test_module_1_unsolved_gets_zero_and_every_failure_names_an_exercise(module_1_graded):
    unsolved = module_1_graded[0]["unsolved"]
    assert unsolved.points == 0 and not unsolved.run.records
    assert {v for v in _verdicts(unsolved).values()} == {"missing", "by hand"}
    assert not unsolved.run.stopped, unsolved.run.stopped  # the kernel survives to the end
    failed = [c for c in unsolved.run.cells if c.status != "ok"]
    assert failed and all(c.status == "error" for c in failed)
    for c in failed:
        assert re.search(r"(pre-lab|lab) \d", c.evalue), (c.index, c.ename, c.evalue)
        assert c.ename == "NotImplementedError" or "not computed yet" in c.evalue, c.evalue
    # the set-up, the data, the robot and its experiments need no exercise: those cells run
    nb = nbformat.read(unsolved.submission, as_version=4)
    for snippet in ("p.table()", "plateau = np.median(gain_data[low])",
                    "robot = Robot(environment=Free())", "grid = experiments.step_test(robot"):
        index = next(i for i, c in enumerate(nb.cells) if snippet in c.source)
        assert unsolved.run.cell(index).status == "ok", snippet


def test_module_1_an_exercise_that_does_not_need_an_unsolved_one_runs(module_1_graded):
    got = _verdicts(module_1_graded[0]["partial"])
    done = [k for k in got if k.startswith(("m1.J_eq", "m1.G_", "m1.tau_", "m1.lab.Kp",
                                            "m1.lab.Kd")) and k != "m1.lab.Kp_limit"]
    assert {got[k] for k in done} == {"right"}, {k: got[k] for k in done}
    # lab 1 runs on the robot without pre-lab 6's gains; pre-lab 5 and 6 are not done
    for key in ("m1.p.Kp_limit_full", "m1.pd.Kp", "m1.lab.Kp_limit", "m1.lab.bandwidth"):
        assert got[key] == "missing", key
    rows = {r["key"]: r for r in module_1_graded[1] if r["submission"].startswith("partial")}
    assert "not done yet" in rows["m1.pd.Kp"]["detail"]
    assert "do pre-lab 6 first" in rows["m1.pd.Kp"]["detail"] or "pre-lab 6" in rows[
        "m1.pd.Kp"]["detail"]


def test_answers_display_units_literally():
    # the key's units carry "*": in a notebook they must not turn into italics
    assert answers._md_text("N*m/rad") == "N\\*m/rad"
