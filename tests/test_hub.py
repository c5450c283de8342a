"""The course on JupyterHub as a class meets it (root only: the hub starts each student's
server as that student; CI runs as root).

``make hub-install`` builds the hub in a folder under /tmp (or ``$HANDSON_HUB_PREFIX`` is
reused); two throwaway students and an instructor are made, the hub starts on free loopback
ports, and all three log in through the form and spawn at once, as a class arrives. Each student
runs Module 1's first cells in a kernel of their own over the websocket, and finds from it that
they can read neither the other's files nor the solutions. Then nbgrader's exchange as the hub
configures it: the instructor releases an assignment, each student fetches and submits it as
themselves, the instructor collects, and ``handson-lab grade`` of the collected folder names
both. Users, groups, processes and the folder go at the end, whatever happened, and nothing of
the test is left running or in the temporary folders.
"""
from __future__ import annotations

import csv
import json
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nbformat
import pytest

from conftest import solution_key
from hub_harness import PER_STUDENT, REPO, Browser, Hub, Users, install, left_behind, remove_tree

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="needs root (CI runs as root)")

FIXTURE = REPO / "tests" / "fixtures" / "fixture_motor.ipynb"
MODULE1 = "handson-sea/notebooks/01_motion_control.ipynb"
PRACTICE = "practice"  # the nbgrader assignment of the exchange test


def _each(function, items):
    """``function`` on every item at once (a thread each: the hub and the users' servers do the
    work), the results in order; the first failure is raised."""
    items = list(items)
    with ThreadPoolExecutor(len(items)) as pool:
        return list(pool.map(function, items))


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """``{"root", "prefix", "users", "hub", "students", "instructor"}``, all removed after (the
    hub's log is kept in pytest's folder, ``hub-log*/hub.log``)."""
    root = Path(tempfile.mkdtemp(prefix="handson-hub-"))
    root.chmod(0o755)  # the students' homes and the hub's installation are in here
    users = Users(root)
    hub = None
    try:
        prefix = install(root / "prefix")
        students, instructors = users.group("students"), users.group("instructors")
        names = [users.add("a", students), users.add("b", students)]
        teacher = users.add("t", instructors)
        hub = Hub(prefix, root, students, instructors)
        yield {"root": root, "prefix": prefix, "users": users, "hub": hub,
               "students": names, "instructor": teacher}
    finally:
        if hub is not None:
            hub.stop()
            shutil.copy(hub.log, tmp_path_factory.mktemp("hub-log"))
        left = left_behind(root, users)
        users.remove()
        remove_tree(root)
        assert not users.processes()
        assert not left, left


def _log_in_and_spawn(world):
    """The students and the instructor logged in and spawned, all at once:
    ``{name: (browser, lab url)}``."""
    names = [*world["students"], world["instructor"]]

    def arrive(name):
        b = Browser(world["hub"], name, world["users"].passwords[name])
        return b, b.spawn()

    return dict(zip(names, _each(arrive, names)))


def _home(name: str) -> Path:
    return Path(pwd.getpwnam(name).pw_dir)


def _both_students_log_in_and_land_in_jupyterlab(world, sessions):
    for name in world["students"]:
        assert sessions[name][1].split("?")[0].endswith(f"/user/{name}/lab")


def _each_student_gets_the_student_edition_with_its_data(world):
    for name in world["students"]:
        home = _home(name) / "handson-sea"
        notebooks = sorted(p.name for p in (home / "notebooks").glob("*.ipynb"))
        assert notebooks == sorted(p.name for p in (REPO / "notebooks").glob("[0-9]*.ipynb"))
        for p in (home / "notebooks").glob("*.ipynb"):
            nb = nbformat.read(p, as_version=4)
            assert nb.metadata["handson_lab"]["edition"] == "student"
            assert "### BEGIN SOLUTION" not in p.read_text()
            assert p.stat().st_uid == pwd.getpwnam(name).pw_uid
        assert sorted(f.name for f in (home / "data").iterdir()) == sorted(
            f.name for f in (REPO / "data").iterdir())


def _in_a_kernel_of_their_own(world, sessions, name):
    """Module 1's first cells in ``name``'s kernel, then what that kernel may and may not do:
    it runs as ``name`` in the notebook's folder with the data beside it, under the memory
    limit, and reads neither the other student's files nor the solutions."""
    import math

    from handson_lab.params import TABLE1

    browser = sessions[name][0]
    other = next(s for s in world["students"] if s != name)
    k = browser.kernel(MODULE1)
    try:
        nb = nbformat.read(_home(name) / MODULE1, as_version=4)
        for source in [c.source for c in nb.cells if c.cell_type == "code"][:3]:
            r = k.run(source)
            assert r["status"] == "ok", (name, r)
            # the engine the first cell imports comes compiled with the hub (make hub)
            assert "compiling the virtual robot's engine" not in r["stdout"], r["stdout"]
        r = k.run("import getpass, json, os, resource\n"
                  "print(json.dumps({'user': getpass.getuser(), 'cwd': os.getcwd(), "
                  "'data': sorted(os.listdir('../data')), 'k_e': k_e, "
                  "'limit': resource.getrlimit(resource.RLIMIT_DATA)[0]}))")
        got = json.loads(r["stdout"].strip().splitlines()[-1])
        assert got["user"] == name
        assert got["cwd"] == str(_home(name) / "handson-sea" / "notebooks")
        assert "bode_example.csv" in got["data"]
        assert math.isclose(got["k_e"], 1 / TABLE1.Kb, rel_tol=1e-12)
        # neither the other student's work nor the solutions
        theirs = _home(other) / MODULE1
        solutions = REPO / "notebooks" / "01_motion_control.ipynb"
        for path in (theirs, _home(other), solutions, REPO / "notebooks"):
            r = k.run(f"import os\nprint(os.access({str(path)!r}, os.R_OK))")
            assert r["stdout"].strip() == "False", (name, path, r)
        r = k.run(f"open({str(theirs)!r}).read()")
        assert r["status"] == "error" and r["error"].startswith("PermissionError"), r
        if Path("/run/systemd/system").is_dir():  # SystemdSpawner: the limit is the unit's
            return
        # without systemd, each process of a student's carries the memory limit ...
        limit = PER_STUDENT["memory_limit_mib"] * 2**20
        assert got["limit"] == limit
        # ... and a kernel asking for more than that gets a MemoryError, not the machine
        r = k.run(f"x = bytearray({limit})")
        assert r["status"] == "error" and r["error"].startswith("MemoryError"), r
    finally:
        k.close()


def _students_see_assignments_but_not_formgrader(world, sessions):
    for name in world["students"]:
        b = sessions[name][0]
        assert b.api("GET", "/assignments?course_id=handson-sea").ok
        assert b.api("GET", "/formgrader").status_code == 404


def _the_instructor_gets_formgrader_and_the_nbgrader_course(world, sessions):
    t = world["instructor"]
    assert sessions[t][1].split("?")[0].endswith(f"/user/{t}/lab")
    assert sessions[t][0].api("GET", "/formgrader").ok
    course = _home(t) / "handson-sea-course"
    assert (course / "source" / "m1" / "01_motion_control.ipynb").exists()
    assert (course / "source" / "m1" / "data" / "bode_example.csv").exists()


def _as(name: str, world, args, cwd: Path, student: bool = True):
    """Run ``args`` as ``name`` with the environment the hub gives a student's (or an
    instructor's) server."""
    prefix = world["prefix"]
    pw = pwd.getpwnam(name)
    config = [str(prefix / "config" / "common")]
    if student:
        config.insert(0, str(prefix / "config" / "student"))
    env = {"PATH": f"{prefix / 'venv' / 'bin'}:/usr/bin:/bin", "HOME": pw.pw_dir,
           "USER": name, "LANG": "C.UTF-8", "JUPYTER_CONFIG_PATH": os.pathsep.join(config),
           "HANDSON_NBGRADER_EXCHANGE": str(world["hub"].exchange)}
    if not student:
        env["HANDSON_NBGRADER_COURSE"] = str(_home(name) / "handson-sea-course")
    r = subprocess.run(args, cwd=cwd, env=env, user=pw.pw_uid, group=pw.pw_gid,
                       extra_groups=[], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-2000:])
    return r


def _two_students_submit_through_nbgrader_and_grade_names_both(world):
    from handson_lab.student import write_nbgrader_course

    t = world["instructor"]
    course = _home(t) / "handson-sea-course"
    # a short assignment (the test fixture, a Module 6 exercise) joins the instructor's course
    tmp = world["root"] / "fixture-course"
    write_nbgrader_course([FIXTURE], tmp, REPO / "data")
    subprocess.run(["cp", "-r", str(tmp / "source" / "m6"), str(course / "source" / PRACTICE)],
                   check=True)
    subprocess.run(["chown", "-R", f"{t}:", str(course / "source" / PRACTICE)], check=True)
    nbgrader = str(world["prefix"] / "venv" / "bin" / "nbgrader")
    _as(t, world, [nbgrader, "generate_assignment", PRACTICE], course, student=False)
    _as(t, world, [nbgrader, "release_assignment", PRACTICE], course, student=False)

    def fetch_and_submit(name):
        home = _home(name)
        _as(name, world, [nbgrader, "fetch_assignment", PRACTICE], home)
        # the fetched assignment has its data beside it, where the notebook reads it
        assert (home / PRACTICE / "data" / "bode_example.csv").exists()
        _as(name, world, [nbgrader, "submit", PRACTICE], home)

    _each(fetch_and_submit, world["students"])
    _as(t, world, [nbgrader, "collect", PRACTICE], course, student=False)
    submitted = course / "submitted"
    assert sorted(p.name for p in submitted.iterdir()) == sorted(world["students"])
    key = solution_key(nbformat.read(FIXTURE, as_version=4), world["root"] / "key")
    grades = world["root"] / "grades"
    r = subprocess.run([sys.executable, "-m", "handson_lab.cli", "grade", str(submitted),
                        "--key", str(key), "--out", str(grades), "--jobs", "2"],
                       capture_output=True, text=True, timeout=600,
                       env={**os.environ, "HANDSON_LAB_HEADLESS": "1"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    with open(grades / "grades.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    named = {row["submission"] for row in rows}
    assert named == {f"{name}/{PRACTICE}/{FIXTURE.name}" for name in world["students"]}
    for name in world["students"]:
        assert f"{name}/{PRACTICE}/{FIXTURE.name}: 0 of" in r.stdout  # handed in unsolved


def test_a_class_on_the_hub(world):
    """One test, so that one hub serves every check (xdist runs a test on one worker)."""
    sessions = _log_in_and_spawn(world)
    _both_students_log_in_and_land_in_jupyterlab(world, sessions)
    _each_student_gets_the_student_edition_with_its_data(world)
    _each(lambda name: _in_a_kernel_of_their_own(world, sessions, name), world["students"])
    _students_see_assignments_but_not_formgrader(world, sessions)
    _the_instructor_gets_formgrader_and_the_nbgrader_course(world, sessions)
    _two_students_submit_through_nbgrader_and_grade_names_both(world)
