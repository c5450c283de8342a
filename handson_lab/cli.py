"""The ``handson-lab`` console command.

``handson-lab key [NOTEBOOK ...] [--out DIR] [--executed DIR]`` executes the solution notebooks
(copies in memory: the files on disk are never written) and writes the answer key from what they
record; ``--executed`` also saves each notebook as it ran, outputs and all. It fails if a number
the notebooks' prose quotes disagrees with its computation (see :mod:`handson_lab.quotes`).

``handson-lab student [NOTEBOOK ...] --out DIR [--key KEY.json]`` writes the student edition of
each notebook (see :mod:`handson_lab.student`); with ``--key``, it fails if an edition shows a
value of its module's keys, or computes one as it runs unsolved. ``--nbgrader COURSE_DIR``
instead of ``--out`` writes an nbgrader course's ``source/<module>/`` folders.

``handson-lab grade SUBMISSION.ipynb|FOLDER ... --out DIR [--key KEY.json] [--timeout S]
[--jobs N] [--unsafe-no-sandbox]`` runs each submission in a bubblewrap sandbox and grades it
(see :mod:`handson_lab.grading`); a folder is a folder of notebooks, nbgrader's
``<student>/<module>/`` layout, or an nbgrader course (its ``submitted/``). Without ``--key``, the key is made first from the solution
notebooks, in a temporary folder.

``handson-lab sweep --amplitude A [--bias B] [--preset module6] [--seed N] --out DIR`` runs the
original Module 6 protocol on the identified virtual robot and writes ``DIR/BW_<A>_<bias>.mat``
(``t_all``, ``f_all``, ``vgain``), the format of the real robot's logs, which the original
MATLAB scripts and :func:`handson_lab.matlog.read_bode_log` read; the file says it is simulated
(``simulated_by``, and its header). A and bias are checked against what the robot can do
(:mod:`handson_lab.experiments.limits`); a run that saturates the amplifier is named.

No command replaces a file it did not write in the same run: where one is there already, it
stops before doing anything, names the file and writes nothing, unless told ``--force``.
``grade``'s hand-grading sheet (``DIR/hand-grades.csv``, :mod:`handson_lab.hand_grades`) is
never replaced: every run reads it and keeps what was entered. A bad argument or path ends in
one line naming it (exit status 2), a refusal in one line too (exit status 1).

``handson-lab report NOTEBOOK [--out DIR] [--name "..."] [--format pdf|html] [--execute]
[--with-feedback FILE]`` writes the report a student hands in, ``DIR/<notebook>-report.pdf``,
from the notebook's saved outputs or a run made first (see :mod:`handson_lab.report`).

``handson-lab board --module N [--setup S] --pty [--speed X | --fast]`` serves a virtual board
(:class:`handson_lab.rig.VirtualBoard`) on a pseudo-terminal and prints its path; connect to
it as to the real board (``handson_lab.rig.connect(path, module=N)``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

from . import answers
from ._args import check_notebooks as _check_paths, fail as _fail, out_dir as _out_dir, \
    refusal as _refusal, warn as _warn

_MODULE = re.compile(r"^0?([1-6])_")
_ROOT = Path(__file__).resolve().parents[1]


def default_notebooks() -> list[Path]:
    """``notebooks/*.ipynb`` of the checkout this package runs from (or of the working dir)."""
    for root in (Path.cwd(), _ROOT):
        found = sorted((root / "notebooks").glob("[0-9]*.ipynb"))
        if found:
            return found
    return []


def module_of(path: Path) -> str | None:
    """``"m1"`` for ``01_motion_control.ipynb``; ``None`` if the name does not say."""
    m = _MODULE.match(path.name)
    return f"m{m.group(1)}" if m else None


def _nbclient():
    try:
        import nbformat
        from nbclient import NotebookClient
    except ImportError:  # pragma: no cover - depends on the install
        raise SystemExit("this command needs nbclient: pip install 'handson-lab[key]'")
    return nbformat, NotebookClient


def execute(path: Path, *, timeout: int = 600) -> list[str]:
    """Execute a notebook headless in its own folder, raising on the first failing cell.

    Returns what the cells wrote to stderr (warnings, mostly): a solution notebook should
    write nothing there.
    """
    return execute_checked(path, timeout=timeout)[0]


def execute_checked(path: Path, *, timeout: int = 600,
                    save_to: Path | None = None) -> tuple[list[str], list, dict]:
    """:func:`execute`, evaluating the numbers its prose quotes where the prose stands.

    Returns the stderr lines, the notebook's quotes (:func:`handson_lab.quotes.find_quotes`)
    and what their expressions evaluated to (:func:`handson_lab.quotes.read_probes`). With
    ``save_to``, the notebook as it ran (its outputs, without the probes) is written there.
    """
    from . import quotes

    nbformat, NotebookClient = _nbclient()
    nb = nbformat.read(path, as_version=4)
    try:
        found = quotes.find_quotes(nb.cells)
    except quotes.QuoteError as exc:
        raise quotes.QuoteError(f"{path.name}, {exc}") from None
    original = len(nb.cells)
    nb.cells, probes = quotes.probe_cells(nb)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    evaluated = quotes.read_probes(nb.cells, probes)
    index = [i for i, cell in enumerate(nb.cells) if i not in probes]  # the notebook's own
    assert len(index) == original
    if save_to is not None:
        ran = nbformat.from_dict(nb)
        ran.cells = [nb.cells[i] for i in index]
        nbformat.write(ran, save_to)
    stderr = [f"{path.name}, cell {k}: {out.get('text', '').strip()}"
              for k, i in enumerate(index) if nb.cells[i].cell_type == "code"
              for out in nb.cells[i].get("outputs", [])
              if out.get("output_type") == "stream" and out.get("name") == "stderr"]
    return stderr, found, evaluated


class KeyBuild(NamedTuple):
    """What :func:`build_key` made: the answers, the notebooks' stderr lines, and the numbers
    their prose quotes that disagree with the computation (one line each)."""

    answers: list
    stderr: list[str]
    quote_problems: list[str]


def build_key(notebooks: list[Path], out: Path, *, timeout: int = 600,
              executed: Path | None = None) -> KeyBuild:
    """Execute ``notebooks``, collect what they record, write the key into ``out`` (and each
    notebook as it ran, outputs and all, into ``executed``, under its own name).

    The key also lists the notebooks' prose answers (nbgrader Markdown answer cells) for
    grading by hand. Every number the notebooks' prose quotes with a tag
    (:mod:`handson_lab.quotes`) is checked against the key or the expression it names.

    Raises
    ------
    handson_lab.markup.MarkupError
        If a notebook's solution markup has problems.
    """
    from . import markup, quotes

    nbformat, _ = _nbclient()
    by_hand = []
    for nb in notebooks:
        parsed = nbformat.read(nb, as_version=4)
        problems = markup.check_markup(parsed, module_of(nb))
        if problems:
            raise markup.MarkupError(f"{nb.name}: " + "; ".join(problems))
        by_hand += markup.prose_answers(parsed)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "answers.jsonl"
        log.touch()
        env_before = {k: os.environ.get(k) for k in (answers.ANSWERS_ENV,
                                                     "HANDSON_LAB_HEADLESS")}
        os.environ[answers.ANSWERS_ENV] = str(log)
        os.environ["HANDSON_LAB_HEADLESS"] = "1"
        stderr: list[str] = []
        quoted = []
        try:
            for nb in notebooks:
                print(f"executing {nb} ...", flush=True)
                lines, found, evaluated = execute_checked(
                    nb, timeout=timeout, save_to=None if executed is None else executed / nb.name)
                stderr += lines
                quoted.append((nb, found, evaluated))
        finally:
            for k, v in env_before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        latest: dict[str, answers.Answer] = {}
        for line in log.read_text(encoding="utf-8").splitlines():
            if line.strip():
                a = answers.Answer.from_dict(json.loads(line))
                latest[a.key] = a
    recs = list(latest.values())
    paths = answers.write_key(recs, out, by_hand)
    for p in paths.values():
        print(f"wrote {p}")
    values = answers.load_key(paths["json"])
    disagree = []
    for nb, found, evaluated in quoted:
        wrong = quotes.check_quotes(found, values, evaluated)
        disagree += [f"{nb.name}, {w}" for w in wrong]
        print(f"{nb.name}: {len(found) - len(wrong)} of {len(found)} quoted numbers agree "
              "with the computation")
    return KeyBuild(recs, stderr, disagree)


def _read_key(parser, path: Path):
    """``--key``, read once (it may be a pipe, ``--key <(...)``); a bad one is a bad argument."""
    if not path.exists() or path.is_dir():
        parser.error(f"--key {path}: no such file")
    try:
        return answers.read_key(path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"--key {path}: not a readable answer key ({exc})")


def _notebooks(parser, args) -> list[Path]:
    """The notebooks named on the command line, or ./notebooks' own; each must exist."""
    notebooks = args.notebooks or default_notebooks()
    if not notebooks:
        parser.error("no notebooks given and none found in ./notebooks")
    _check_paths(parser, notebooks)
    return notebooks


def _key_command(parser, args) -> int:
    from .markup import MarkupError
    from .quotes import QuoteError

    notebooks = _notebooks(parser, args)
    if args.timeout <= 0:
        parser.error(f"--timeout must be a positive number of seconds, got {args.timeout}")
    ran = [] if args.executed is None else [args.executed / nb.name for nb in notebooks]
    if any(r.resolve() == nb.resolve() for r, nb in zip(ran, notebooks)):
        parser.error(f"--executed {args.executed}: the run would replace the notebooks "
                     "themselves; give another folder")
    refusal = _refusal(sorted(args.out.glob("answer-key.*")) + ran, args.force)
    if refusal:
        return _fail("key", refusal)
    _out_dir(parser, args.out)
    if args.executed is not None:
        _out_dir(parser, args.executed, "--executed")
    try:
        recs, stderr, disagree = build_key([nb.resolve() for nb in notebooks], args.out,
                                           timeout=args.timeout, executed=args.executed)
    except MarkupError as exc:
        print(f"solution markup: {exc}", file=sys.stderr)
        return 1
    except QuoteError as exc:
        print(f"prose: {exc}", file=sys.stderr)
        return 1
    for line in stderr:
        print(f"stderr: {line}", file=sys.stderr)
    modules = {m for m in map(module_of, notebooks) if m}
    missing = answers.missing_keys(recs, sorted(modules))
    if missing:
        print("missing from the answer key: " + ", ".join(missing), file=sys.stderr)
        return 1
    for line in disagree:
        print(f"prose: {line}", file=sys.stderr)
    if disagree:
        return 1
    print(f"{len(recs)} results from {len(notebooks)} notebook(s)")
    return 0


def _student_command(parser, args) -> int:
    from .markup import MarkupError
    from .student import write_student_editions

    notebooks = _notebooks(parser, args)
    if (args.out is None) == (args.nbgrader is None):
        parser.error("give --out DIR (the student editions) or --nbgrader COURSE_DIR")
    if args.nbgrader is not None:  # the folders nbgrader reads: source/<module>/
        targets = [args.nbgrader / "source" / (module_of(nb) or "?") / nb.name
                   for nb in notebooks]
    else:
        targets = [args.out / nb.name for nb in notebooks]
    for nb, target in zip(notebooks, targets):
        if target.resolve() == nb.resolve():
            parser.error(f"--out {args.out}: the edition of {nb} would replace the notebook "
                         "itself; give another folder")
        if targets.count(target) > 1:
            parser.error(f"two notebooks are named {nb.name}: their editions would be one file")
    key = _read_key(parser, args.key)[0] if args.key else None
    refusal = _refusal(targets, args.force)
    if refusal:
        return _fail("student", refusal)
    _out_dir(parser, args.out if args.nbgrader is None else args.nbgrader)
    try:
        if args.nbgrader is not None:
            from .student import write_nbgrader_course

            written = write_nbgrader_course(notebooks, args.nbgrader, _ROOT / "data")
        else:
            written = write_student_editions(notebooks, args.out)
    except MarkupError as exc:
        print(f"solution markup: {exc}", file=sys.stderr)
        return 1
    for p in written:
        print(f"wrote {p}")
    if key is not None:
        import nbformat

        from .student import edition_leaks, student_edition

        # an nbgrader source holds the solutions, which nbgrader's release replaces: what the
        # students get is checked as the student edition, which differs only in the stubs
        editions = [(p, nbformat.read(p, as_version=4) if args.nbgrader is None else
                     student_edition(nbformat.read(nb, as_version=4), source_name=nb.name))
                    for p, nb in zip(written, notebooks)]
        leaks = edition_leaks(editions, key, data_dir=_ROOT / "data", module_of=module_of)
        for line in leaks:
            print(line, file=sys.stderr)
        if leaks:
            return 1
    return 0


def _submissions(parser, paths: list[Path]) -> list[tuple[str, Path]]:
    from .grading import find_submissions

    found: list[tuple[str, Path]] = []
    for p in paths:
        if p.is_dir():
            found += find_submissions(p)
        elif p.is_file():
            found.append((p.name, p))
        else:
            parser.error(f"no such submission: {p}")
    if not found:
        parser.error("no submissions (*.ipynb) found")
    return found


def _grade_command(parser, args) -> int:
    from . import grading
    from .hand_grades import HAND_GRADES, HandSheet, SheetError
    from .markup import MarkupError
    from .sandbox import Limits

    named = _submissions(parser, args.submissions)
    subs = [p for _, p in named]
    try:
        limits = Limits(args.timeout, args.notebook_timeout, args.max_output)
    except ValueError as exc:
        parser.error(str(exc))
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    if args.data is not None and not args.data.is_dir():
        parser.error(f"--data {args.data}: no such folder")
    data = args.data if args.data is not None else _ROOT / "data"
    key_given = _read_key(parser, args.key) if args.key else None
    if not args.unsafe_no_sandbox:
        from . import bubblewrap

        why = bubblewrap.refusal(args.key, data if data.is_dir() else None)
        if why:
            return _fail("grade", why)
    feedback = args.out / "feedback"
    refusal = _refusal([args.out / "grades.csv", args.out / "summary.md",
                        *(sorted(feedback.iterdir()) if feedback.is_dir() else [])], args.force)
    if refusal:
        return _fail("grade", refusal + f" (the points entered in {HAND_GRADES} are kept "
                                        "either way)")
    try:
        sheet = HandSheet.read(args.out / HAND_GRADES)
    except SheetError as exc:
        return _fail("grade", str(exc))
    _out_dir(parser, args.out)
    if args.unsafe_no_sandbox:
        _warn("--unsafe-no-sandbox: submissions run as you and can read and change what you can")
    else:
        print(f"each submission runs in a {bubblewrap.describe()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="handson-key-") as tmp:
        if args.key:
            key_path = args.key.resolve()
            if args.unsafe_no_sandbox and _ROOT in key_path.parents:
                print(f"warning: the key {key_path} is inside the course pack ({_ROOT}), "
                      "where a submission can look for it; keep it elsewhere",
                      file=sys.stderr)
        else:
            modules = {args.module} if args.module else {
                grading.submission_module(grading.read_submission(p), p) for p in subs}
            if None in modules:
                parser.error("a submission's module is unknown: give --module or --key")
            notebooks = [nb for nb in default_notebooks() if module_of(nb) in modules]
            if len(notebooks) < len(modules):
                parser.error(f"no solution notebooks for {', '.join(sorted(modules))}: "
                             "give --key")
            print("making the key from " + ", ".join(nb.name for nb in notebooks), flush=True)
            try:
                build_key([nb.resolve() for nb in notebooks], Path(tmp))
            except MarkupError as exc:
                return _fail("grade", f"solution markup: {exc}")
            key_given = answers.read_key(Path(tmp) / "answer-key.json")
        key, by_hand = key_given

        def progress(run):
            print(f"ran {run.notebook} in {run.seconds:.1f} s (its kernel started in "
                  f"{run.startup:.1f} s)" + (f" ({run.stopped})" if run.stopped else ""),
                  flush=True)

        reports = grading.grade(subs, args.out, answers=key, by_hand=by_hand, limits=limits,
                                names=[n for n, _ in named],
                                jobs=args.jobs, module=args.module,
                                data_dir=data if data.is_dir() else None, progress=progress,
                                confine=not args.unsafe_no_sandbox, hand_sheet=sheet)
    for r in reports:
        print(f"{r.label}: {r.points:g} of {r.out_of:g} points"
              + (f" (+{r.by_hand:g} by hand)" if r.by_hand else ""))
    print(f"wrote {args.out / 'grades.csv'}, {args.out / 'summary.md'} and "
          f"{len(reports)} feedback file(s) in {feedback}")
    prose = [v for r in reports for v in r.verdicts if v.verdict == "by hand"]
    if prose:  # graded in the sheet or in nbgrader's Formgrader
        left = sum(v.points is None for v in prose)
        print(f"hand grading: {sheet.path}, {len(prose) - left} of {len(prose)} answer(s) "
              "graded" + ("; enter the points there and run grade again" if left else ""))
    for line in sheet.warnings:
        _warn(line)
    return 0


def _what_log(path: Path) -> str:
    """What a log already there is, for a refusal."""
    from .matlog import read_bode_log

    try:
        mark = read_bode_log(path).simulated_by
    except ValueError:
        return "not a log this package reads"
    return (f"a simulated log: {mark}" if mark else
            "a log with no simulation mark, as the real robot's logs have none")


def _sweep_command(parser, args) -> int:
    import math

    from .experiments.bandwidth import MODULE6_BIAS_RATIO
    from .experiments.limits import force_range, saturation_warning
    from .experiments.sweep import force_bandwidth_sweep
    from .matlog import log_filename, write_bode_log
    from .presets import PRESETS

    if args.preset not in PRESETS:
        parser.error(f"--preset: unknown preset {args.preset!r}; presets: {', '.join(PRESETS)}")
    if args.preset != "module6":
        parser.error("--preset: the force sweep runs the Module 6 set-up (module6); "
                     f"{args.preset} is not a force-sweep set-up")
    if not (args.amplitude > 0):
        parser.error(f"--amplitude must be a positive force in N, got {args.amplitude}")
    if args.bias is not None and not math.isfinite(args.bias):
        parser.error(f"--bias must be a finite force in N, got {args.bias}")
    if args.seed < 0:
        parser.error(f"--seed must be a whole number >= 0, got {args.seed}")
    bias = MODULE6_BIAS_RATIO * args.amplitude if args.bias is None else args.bias
    limits = force_range()
    refusal = limits.refusal(args.amplitude, bias, bias_given=args.bias is not None)
    if refusal:
        parser.error(refusal)
    path = args.out / log_filename(args.amplitude, bias)
    refusal = _refusal([path], args.force, _what_log)
    if refusal:
        return _fail("sweep", refusal)
    _out_dir(parser, args.out)
    for line in limits.warnings(args.amplitude, bias):
        _warn(line)
    sweep = force_bandwidth_sweep(args.amplitude, bias=bias, seed=args.seed)
    try:
        write_bode_log(sweep.to_log("f_all"), args.out, overwrite=args.force)
    except FileExistsError:
        return _fail("sweep", f"{path} appeared while the sweep ran; nothing written: give "
                              "--force to replace")
    print(f"wrote {path} (simulated): {sweep.frequencies.size} trials, -3 dB at "
          f"{sweep.bandwidth()}")
    for line in filter(None, [saturation_warning(sweep, limits.v_max),
                              "a trial diverged: its gain means nothing" if sweep.unstable
                              else None]):
        _warn(line)
    return 0


def _board_command(parser, args) -> int:
    import math
    import signal

    from .rig import VirtualBoard

    if not args.pty:
        parser.error("the virtual board serves a pseudo-terminal: pass --pty")
    if args.speed is not None and not args.speed > 0:
        parser.error(f"--speed must be > 0, got {args.speed}")
    speed = math.inf if args.fast else (args.speed or 1.0)
    try:
        board = VirtualBoard(args.module, args.setup, speed=speed, seed=args.seed,
                             duration=args.duration, amplitude=args.amplitude,
                             frequencies=args.frequencies)
    except ValueError as exc:
        parser.error(str(exc))
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with board:
        print(board.port, flush=True)
        print(f"{board.setup.title}: " + ("silent (no serial link)" if board.setup.silent else
              f"a frame every {board.setup.period:g} s") + ("; simulating the run first"
              if not board.setup.silent and board.setup.gains is None else ""),
              file=sys.stderr, flush=True)
        board.start()
        print("streaming (Ctrl-C to stop)", file=sys.stderr, flush=True)
        try:
            while not board.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    print(f"sent {board.sent} frames" + (f", {board.lost_bytes} bytes lost (the host was not "
          "reading)" if board.lost_bytes else ""), file=sys.stderr)
    return 0


def _report_command(parser, args) -> int:
    from .report import report_command

    return report_command(parser, args)


def main(argv: list[str] | None = None) -> int:
    from .report import add_arguments as report_arguments

    parser = argparse.ArgumentParser(prog="handson-lab", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    k = sub.add_parser("key", help="execute the solution notebooks and write the answer key")
    k.add_argument("notebooks", nargs="*", type=Path,
                   help="notebooks to execute (default: notebooks/[0-9]*.ipynb)")
    k.add_argument("--out", type=Path, default=Path("answer-key"),
                   help="output folder (default: ./answer-key)")
    k.add_argument("--timeout", type=int, default=600, help="per-cell timeout, s")
    k.add_argument("--executed", type=Path, metavar="DIR",
                   help="also save each notebook as it ran (outputs and all) into DIR")
    k.add_argument("--force", action="store_true",
                   help="replace an answer key (and saved notebooks) already there")

    s = sub.add_parser("student", help="write the student edition of the solution notebooks")
    s.add_argument("notebooks", nargs="*", type=Path,
                   help="solution notebooks (default: notebooks/[0-9]*.ipynb)")
    s.add_argument("--out", type=Path, help="output folder")
    s.add_argument("--nbgrader", type=Path, metavar="COURSE_DIR",
                   help="write an nbgrader course's source/<module>/ folders (with data/) "
                        "instead, for nbgrader generate_assignment")
    s.add_argument("--key", type=Path,
                   help="answer-key.json: fail if an edition shows one of its values")
    s.add_argument("--force", action="store_true", help="replace editions already there")

    g = sub.add_parser("grade", help="run submissions and grade them against the key")
    g.add_argument("submissions", nargs="+", type=Path, help="notebooks or folders of them")
    g.add_argument("--out", type=Path, required=True, help="folder for grades and feedback")
    g.add_argument("--key", type=Path,
                   help="answer-key.json (default: made from the solution notebooks)")
    g.add_argument("--timeout", type=float, default=60.0, help="time limit per cell, s")
    g.add_argument("--notebook-timeout", type=float, default=600.0,
                   help="time limit per submission, s")
    g.add_argument("--max-output", type=int, default=10_000_000,
                   help="output a cell may write, bytes")
    g.add_argument("--jobs", type=int, default=1, help="submissions run at once")
    g.add_argument("--module", choices=[f"m{k}" for k in range(1, 7)],
                   help="the module of all submissions (m1 ... m6), if they do not say")
    g.add_argument("--unsafe-no-sandbox", action="store_true",
                   help="run submissions without bubblewrap, as you (only for code you trust)")
    g.add_argument("--data", type=Path,
                   help="folder whose files the submissions read as ../data (default: the "
                        "course pack's data/)")
    g.add_argument("--force", action="store_true",
                   help="replace grades.csv, summary.md and feedback already there (the points "
                        "entered in hand-grades.csv are kept either way)")
    w = sub.add_parser("sweep", help="write a simulated Module 6 force-sweep log (BW_<A>_<bias>.mat)")
    w.add_argument("--amplitude", type=float, required=True, help="force amplitude A, N")
    w.add_argument("--bias", type=float, help="bias, N (default -1.5*A, as LAUNCH.m); "
                   "bias ± A within the force sensor's range")
    w.add_argument("--preset", default="module6", help="the original set-up (default module6)")
    w.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    w.add_argument("--out", type=Path, required=True, help="output folder")
    w.add_argument("--force", action="store_true", help="replace a log already there")
    report_arguments(sub.add_parser("report", help="write the report a student hands in, from "
                                                   "the notebook they solved (PDF or HTML)"))
    b = sub.add_parser("board", help="serve a virtual board on a pseudo-terminal (prints "
                                     "its path), speaking the original serial protocol")
    b.add_argument("--module", type=int, required=True, choices=range(1, 7), metavar="N",
                   help="the original module, 1 to 6")
    b.add_argument("--setup", help="the set-up when the module has two (calibration, pulse, "
                                   "mass_spring)")
    b.add_argument("--pty", action="store_true", help="serve a pseudo-terminal")
    b.add_argument("--speed", type=float, help="board time per real time (default 1)")
    b.add_argument("--fast", action="store_true",
                   help="as fast as the simulation goes (waits for the host to read)")
    b.add_argument("--duration", type=float,
                   help="s of board time for the models that run until switched off")
    b.add_argument("--amplitude", type=float, help="the sweep's amplitude (Module 6: N, "
                                                   "Module 1: rad/s)")
    b.add_argument("--frequencies", type=float, nargs="+", help="the sweep's frequencies, Hz")
    b.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    args = parser.parse_args(argv)
    command = {"key": _key_command, "student": _student_command, "grade": _grade_command,
               "sweep": _sweep_command, "board": _board_command, "report": _report_command}
    try:
        return command[args.command](parser, args)
    except OSError as exc:   # a path the checks could not foresee (a full disk, a lost folder)
        return _fail(args.command, str(exc))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
