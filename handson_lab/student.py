"""The student edition of a solution notebook, and the markup that makes it.

The solution notebooks are the worked answers. Their markup says what a student has to do;
``handson-lab student`` (:func:`student_edition`) removes those parts and leaves stubs. The
markup is nbgrader's, so an nbgrader course can use the same notebooks (``nbgrader
generate_assignment`` reads it too).

Markup
------
**Grade ids.** Every marked cell carries nbgrader cell metadata with a ``grade_id`` that names
its exercise: ``m<module>-prelab-<n>`` or ``m<module>-lab-<n>`` (``"m1-prelab-3"``), with an
optional ``-<suffix>`` (letters, digits, ``_``) when one exercise has more than one marked cell,
because nbgrader wants each id once per notebook (``"m1-prelab-3-check"``).

**Code.** A code answer lies between two lines that read exactly ``### BEGIN SOLUTION`` and
``### END SOLUTION`` (indented like the code they enclose), inside a cell whose metadata is
:func:`~handson_lab.markup.solution_metadata` (nbgrader refuses a solution region in an
unmarked cell)::

    "nbgrader": {"solution": true, "grade": false, "locked": false, "task": false,
                 "grade_id": "m1-prelab-3", "schema_version": 3}

A cell may hold several regions; regions do not nest, and each holds whole statements. The
comment lines directly above ``### BEGIN SOLUTION`` state the task: they stay visible, and the
stub quotes their first line. A solution cell without a region is an answer as a whole (below
its leading comment lines), as in nbgrader. What stays *outside* the regions, visible to the
student: the handout's question, the set-up and parameters, plotting and checking helpers, and
every ``record(...)`` line (a ``record`` inside a region is a markup error: the student's values
must reach the grader).

**Prose.** A Markdown answer is a cell of its own with
:func:`~handson_lab.markup.answer_metadata` (nbgrader's manually graded answer:
``"solution": true, "grade": true, "points": ...``); nbgrader's ``### BEGIN SOLUTION`` lines
also work in Markdown, but they render as a heading in the solution. Prose that gives an answer
away (a number, "yes, it goes unstable") belongs in such a cell.

**Values.** The key is made by running the solution (``record(...)``, :mod:`handson_lab.answers`).
Where the handout can be read two ways, the region computes the other reading too and the record
line names it: ``alternatives={"Jg at the gearhead output": J_b}``, and so on for every key the
reading changes downstream (a reading propagates). A key recorded with ``given=True`` is a
number the student is given (a target such as 15 rad/s, a parameter): it may appear in the
student edition. Every other key is *to find*: :func:`find_leaks` looks for its value (in SI, in
the handout's units, and its accepted readings; sign ignored) among the numbers the edition
writes with three or more significant figures, rounded alike (fewer figures, like "15" or
"0.49", are too common to tell).

The student edition
-------------------
* Each code region becomes a stub::

      # YOUR CODE HERE (pre-lab 3): then delete these stub lines.
      from handson_lab.student import unsolved
      unsolved('pre-lab 3', 'J_eq G_full', into=globals())
      # what later cells compute from this exercise's results:
      unsolved('pre-lab 3', 'num_full den_full', into=globals())
      raise NotImplementedError('pre-lab 3: J from the reflected inertias (define J_eq, G_full)')

  :func:`unsolved` binds each listed name to an :class:`Unsolved` placeholder: whatever uses it
  fails with ``NotImplementedError("G_full is not computed yet: do pre-lab 3 first")``. The
  names are the region's that later code reads and, in the exercise's first stub, those that
  visible code computes from them later on (unless they already exist; names that only feed
  the instructor's arguments are left out). So a cell that needs an unsolved exercise names it,
  while exercises that do not need it run. A cell that needs an earlier exercise also starts
  with a comment saying so: ``# Needs the results of pre-lab 3 (G_full): do it first.``
* Each Markdown answer becomes ``**pre-lab 5** — YOUR ANSWER HERE``.
* ``record(...)`` calls lose their instructor-only arguments
  (:data:`handson_lab.answers.GRADING_ARGUMENTS`: notes, accepted readings, tolerances).
* Outputs, execution counts and notebook metadata other than the kernel's are dropped; the
  notebook metadata says ``"handson_lab": {"edition": "student", "module": "m1", ...}``.

See Also
--------
handson_lab.markup : reads and checks this markup.
handson_lab.grading : grades submissions against the key.
"""

from __future__ import annotations

import ast
import copy
import json
import math
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from .markup import (MarkupError, Region, bound_names, check_markup, exercise_of,
                     is_record_call, nbgrader_meta, parse_code, read_names, regions,
                     strip_markers)

__all__ = ["TEXT_STUB", "Leak", "Unsolved", "unsolved", "student_edition", "fill_in",
           "find_leaks", "number_renderings", "write_student_editions"]

TEXT_STUB = "YOUR ANSWER HERE"


# --- placeholders ---------------------------------------------------------------------------

class Unsolved:
    """Stands for a result of an exercise the student has not done yet.

    Any use (arithmetic, ``float``, formatting, attributes, NumPy, SymPy, ``record``) raises
    ``NotImplementedError`` naming the exercise to do first; only ``repr`` works.
    """

    _handson_unsolved = True  # recognised by handson_lab.answers.record
    __slots__ = ("name", "exercise")
    __hash__ = object.__hash__

    def __init__(self, name: str, exercise: str):
        self.name = name
        self.exercise = exercise

    @property
    def message(self) -> str:
        """What the error says: the name and the exercise to do first."""
        return f"{self.name} is not computed yet: do {self.exercise} first"

    def __getattr__(self, attr):
        if attr.startswith("_"):  # protocols probed with hasattr (NumPy, IPython) stay absent
            raise AttributeError(attr)
        raise NotImplementedError(self.message)

    def __repr__(self):
        return f"<{self.name}: not computed yet, do {self.exercise} first>"


def _fail(self, *args, **kwargs):
    raise NotImplementedError(self.message)


for _op in ("bool float int index complex len iter reversed getitem setitem delitem contains "
            "call str format bytes array array_ufunc array_function eq ne lt le gt ge add radd "
            "sub rsub mul rmul truediv rtruediv floordiv rfloordiv mod rmod divmod pow rpow "
            "matmul rmatmul neg pos abs invert round trunc floor ceil enter exit").split():
    setattr(Unsolved, f"__{_op}__", _fail)
del _op


def unsolved(exercise: str, names: str, *, into: dict) -> None:
    """Bind each of the space-separated ``names`` in ``into`` to an :class:`Unsolved`.

    Called by the stubs of the student edition with ``into=globals()``.
    """
    for name in names.split():
        into[name] = Unsolved(name, exercise)


# --- dependencies between exercises ---------------------------------------------------------

@dataclass
class _Stub:
    """What one stub declares: the names the student defines, and placeholders."""

    define: list[str]              # what the exercise's code must define (visible code reads it)
    own: list[str]                 # placeholders for the region's names that later code reads
    later: list[tuple[str, list[str]]]  # (exercises to do first, names later cells compute)


@dataclass
class _Plan:
    """What the student edition of each cell needs: placeholders per stub, dependency notes."""

    labels: dict[int, str]                 # cell -> exercise label of its grade id
    stubs: dict[tuple[int, int], _Stub]    # (cell, region) -> its stub
    needs: dict[int, dict[str, list[str]]]  # cell -> {exercise: [names]}

    def stub(self, i: int, k: int) -> _Stub:
        return self.stubs.get((i, k), _Stub([], [], []))


def _plan(nb) -> _Plan:
    """Follow each exercise's results through the notebook (names, in cell order).

    A name is *tainted* by an exercise when a region of it binds the name, or visible code binds
    it from tainted names, or after a region or a tainted read in the same cell (where the cell
    stops when the exercise is not done). A cell
    *needs* an exercise when it reads a name that exercise tainted before binding it itself. A
    stub declares placeholders for its region's names that later code reads, and the exercise's
    first stub also for the names it taints downstream that nothing bound before. Names that
    only feed the instructor's arguments (``alternatives=...``) are left out: the student's code
    does not need them.
    """
    cells = nb["cells"]
    n = len(cells)
    labels: dict[int, str] = {}
    regs_of: dict[int, list[Region]] = {}
    region_names: dict[int, list[list[str]]] = {}
    region_stmts: list[tuple[list[str], set[str]]] = []
    stmts_of: dict[int, list[tuple[int | None, list[str], set[str], int, bool]]] = {}
    visible: list[set[str]] = [set() for _ in range(n)]
    for i, cell in enumerate(cells):
        if cell["cell_type"] != "code":
            continue
        regs = regions(cell, i) if nbgrader_meta(cell).get("solution") else []
        if regs:
            labels[i] = exercise_of(nbgrader_meta(cell).get("grade_id", ""))[1]
            regs_of[i] = regs
            trees = [parse_code(textwrap.dedent(r.body)) for r in regs]
            region_names[i] = [bound_names(t) if t is not None else [] for t in trees]
            region_stmts += [(bound_names(st), read_names(st))
                             for t in trees if t for st in t.body]
        tree = parse_code(cell["source"])
        if tree is None:
            continue
        first_region = min((r.start for r in regs), default=math.inf)
        stmts = []
        for stmt in tree.body:  # (region, bound, read, line, after or around a region)
            lo, hi = stmt.lineno - 1, stmt.end_lineno - 1
            k = next((k for k, r in enumerate(regs)
                      if ((r.start < lo and hi < r.end) if r.marked else r.start <= lo)), None)
            late = lo > first_region or any(lo <= r.start <= hi for r in regs)
            stmts.append((k, bound_names(stmt), read_names(stmt), stmt.lineno, late))
            if k is None:
                visible[i] |= stmts[-1][2]
        stmts_of[i] = stmts
    # What the student's code needs: what visible code reads, and what region code reads to
    # compute that.
    needed = set().union(*visible)
    grown = True
    while grown:
        grown = False
        for bound, loads in region_stmts:
            if set(bound) & needed and not loads <= needed:
                needed |= loads
                grown = True

    taint: dict[str, set[str]] = {}
    first_bound: dict[str, tuple[int, int]] = {}
    tainted_at: dict[str, tuple[int, int, frozenset]] = {}
    needs: dict[int, dict[str, list[str]]] = {}
    free: list[set[str]] = [set() for _ in range(n)]
    for i, stmts in stmts_of.items():
        own = labels.get(i)
        local: set[str] = set()
        stopped: set[str] = set()  # a statement that reads a placeholder stops the cell there
        dep: dict[str, set[str]] = {}
        for k, bound, loads, line, late in stmts:
            if k is not None and bound and not set(bound) & needed:
                loads = set()  # computes only what the instructor's arguments use
            for name in loads - local:
                free[i].add(name)
                for ex in taint.get(name, ()):
                    if ex != own:
                        dep.setdefault(ex, set()).add(name)
            if k is not None:
                t = {own}
            else:
                reads = set().union(*(taint.get(x, set()) for x in loads))
                t = reads | stopped | ({own} if late else set())
                stopped |= reads
            for name in bound:
                first_bound.setdefault(name, (i, line))
                if t:
                    taint[name] = t
                    tainted_at.setdefault(name, (i, line, frozenset(t)))
                else:
                    taint.pop(name, None)
            local |= set(bound)
        if dep:
            needs[i] = {ex: sorted(names) for ex, names in sorted(dep.items())}
    # names read from cell i on: by the student's visible code, and freely by any needed code
    later_visible, later_any = [set() for _ in range(n + 1)], [set() for _ in range(n + 1)]
    for i in reversed(range(n)):
        later_visible[i] = later_visible[i + 1] | visible[i]
        later_any[i] = later_any[i + 1] | free[i]

    stubs: dict[tuple[int, int], _Stub] = {}
    first_stub: dict[str, tuple[int, int]] = {}
    for i in sorted(regs_of):
        first_stub.setdefault(labels[i], (i, 0))
        for k, names in enumerate(region_names[i]):
            after = later_any[i + 1] | visible[i] | {
                x for kk, b, lo, _, _ in stmts_of.get(i, []) if kk is not None and kk > k
                for x in lo}
            used = [x for x in names if x in after and x in needed]
            define = [x for x in names if x in visible[i] | later_visible[i + 1]]
            stubs[(i, k)] = _Stub(define, used, [])
    for name, (ci, line, t) in sorted(tainted_at.items(), key=lambda kv: kv[1][:2]):
        if name not in later_any[ci + 1] or name not in needed:
            continue  # nothing after its cell uses it
        label = " and ".join(sorted(t))
        for ex in sorted(t):
            if ex not in first_stub:
                continue
            si, sk = first_stub[ex]
            if first_bound[name] < (si, regs_of[si][sk].start + 1):
                continue  # bound before the stub: a placeholder would hide a good value
            stub = stubs[(si, sk)]
            if name in stub.own or any(name in names for _, names in stub.later):
                continue
            group = next((g for g in stub.later if g[0] == label), None)
            if group is None:
                stub.later.append((label, [name]))
            else:
                group[1].append(name)
    return _Plan(labels, stubs, needs)


# --- the student edition --------------------------------------------------------------------

def _unsolved_call(exercise: str, names: list[str]) -> list[str]:
    head = f"unsolved({exercise!r}, "
    chunks = textwrap.wrap(" ".join(names), width=max(40, 92 - len(head)))
    if len(chunks) == 1:
        return [f"{head}{chunks[0]!r}, into=globals())"]
    pad = " " * len(head)
    return ([head + repr(chunks[0] + " ")] + [pad + repr(c + " ") for c in chunks[1:-1]]
            + [f"{pad}{chunks[-1]!r}, into=globals())"])


def _code_stub(region: Region, label: str, stub: _Stub) -> list[str]:
    task = region.task.split(". ")[0].rstrip(".") if region.task else ""
    if stub.define:
        what = ", ".join(stub.define)
        message = f"{label}: {task} (define {what})" if task else \
            f"{label}: write the code that defines {what}"
    else:
        message = f"{label}: {task}" if task else f"{label}: write this part"
    lines = [f"# YOUR CODE HERE ({label}): then delete these stub lines."]
    if stub.own or stub.later:
        lines.append("from handson_lab.student import unsolved")
    if stub.own:
        lines += _unsolved_call(label, stub.own)
    if stub.later:
        lines.append("# what later cells compute from this exercise's results:")
        for exercises, names in stub.later:
            lines += _unsolved_call(exercises, names)
    lines.append(f"raise NotImplementedError({message!r})")
    return [region.indent + line for line in lines]


def _text_stub(label: str) -> str:
    return f"**{label}** — {TEXT_STUB}"


def _strip_grading_arguments(src: str) -> str:
    """``src`` with the instructor-only keyword arguments removed from ``record(...)`` calls."""
    from .answers import GRADING_ARGUMENTS

    tree = parse_code(src)
    if tree is None or "record" not in src:
        return src
    lines = src.split("\n")
    offsets = [0]
    for line in lines:
        offsets.append(offsets[-1] + len(line) + 1)

    def pos(lineno, col):  # ast columns count UTF-8 bytes
        line = lines[lineno - 1]
        return offsets[lineno - 1] + len(line.encode("utf-8")[:col].decode("utf-8"))

    cuts = []
    for node in ast.walk(tree):
        if not is_record_call(node):
            continue
        args = sorted(node.args + node.keywords, key=lambda a: (a.lineno, a.col_offset))
        for k, arg in enumerate(args):
            if isinstance(arg, ast.keyword) and arg.arg in GRADING_ARGUMENTS and k > 0:
                prev = args[k - 1]
                cuts.append((pos(prev.end_lineno, prev.end_col_offset),
                             pos(arg.end_lineno, arg.end_col_offset)))
    merged: list[tuple[int, int]] = []
    for a, b in sorted(cuts):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    for a, b in reversed(merged):
        src = src[:a] + src[b:]
    return src


def _needs_comment(needs: dict[str, list[str]]) -> str:
    parts = [f"{ex} ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''})"
             for ex, names in needs.items()]
    them = "it" if len(parts) == 1 else "them"
    return f"# Needs the results of {'; '.join(parts)}: do {them} first."


def student_edition(nb, *, source_name: str = ""):
    """The student edition of solution notebook ``nb`` (a new notebook; ``nb`` is unchanged).

    Raises
    ------
    MarkupError
        If the markup has problems (:func:`handson_lab.markup.check_markup`).
    """
    problems = check_markup(nb)
    if problems:
        raise MarkupError("; ".join(problems))
    plan = _plan(nb)
    out = copy.deepcopy(nb)
    module = None
    for i, cell in enumerate(out["cells"]):
        meta = nbgrader_meta(cell)
        if meta.get("grade_id"):
            module = module or exercise_of(meta["grade_id"])[0]
        if cell["cell_type"] == "code":
            lines = cell["source"].split("\n")
            regs = regions(cell, i) if meta.get("solution") else []
            for k in reversed(range(len(regs))):
                r = regs[k]
                stub = _code_stub(r, plan.labels[i], plan.stub(i, k))
                lines[r.start:r.end + 1] = stub
            src = _strip_grading_arguments("\n".join(lines))
            if i in plan.needs:
                first, _, rest = src.partition("\n")
                comment = _needs_comment(plan.needs[i])
                src = (f"{first}\n{comment}\n{rest}" if first.startswith("%%")
                       else f"{comment}\n{src}")
            cell["source"] = src
            cell["outputs"] = []
            cell["execution_count"] = None
        elif cell["cell_type"] == "markdown" and meta.get("solution"):
            label = exercise_of(meta["grade_id"])[1]
            regs = regions(cell, i)
            lines = cell["source"].split("\n")
            if regs and regs[0].marked:
                for r in reversed(regs):
                    lines[r.start:r.end + 1] = [_text_stub(label)]
                cell["source"] = "\n".join(lines)
            else:
                cell["source"] = _text_stub(label)
            cell.pop("attachments", None)
        cell.get("metadata", {}).pop("handson_lab", None)
        for k in ("execution", "collapsed", "scrolled"):
            cell.get("metadata", {}).pop(k, None)
    keep = {k: out["metadata"][k] for k in ("kernelspec", "language_info")
            if k in out["metadata"]}
    if module is None:  # no markup yet: the file name says (01_motion_control.ipynb)
        m = re.match(r"^0?([1-6])_", source_name)
        module = f"m{m.group(1)}" if m else None
    keep["handson_lab"] = {"edition": "student", "module": module, "source": source_name}
    out["metadata"] = keep
    return out


def fill_in(student, solution, exercises: Iterable[str] | None = None):
    """``student`` with the stubs replaced by the solution's code: a model submission.

    Parameters
    ----------
    student, solution :
        The student edition and the solution notebook it was made from (cells are matched by
        position: the edition keeps the solution's cells).
    exercises : iterable of str, optional
        Fill only these (``{"pre-lab 1", "pre-lab 3"}``); default: all.

    Raises
    ------
    ValueError
        If a stub is not where the solution has a region: a check of the edition.
    """
    exercises = None if exercises is None else set(exercises)
    plan = _plan(solution)
    out = copy.deepcopy(student)
    if len(out["cells"]) != len(solution["cells"]):
        raise ValueError("the student edition does not have the solution's cells")
    for i, (cell, sol) in enumerate(zip(out["cells"], solution["cells"])):
        if not nbgrader_meta(sol).get("solution"):
            continue
        label = exercise_of(nbgrader_meta(sol)["grade_id"])[1]
        if exercises is not None and label not in exercises:
            continue
        regs = regions(sol, i)
        if sol["cell_type"] == "markdown":
            cell["source"] = strip_markers(sol)
            continue
        src = cell["source"]
        at = 0
        for k, r in enumerate(regs):
            stub = "\n".join(_code_stub(r, plan.labels[i], plan.stub(i, k)))
            found = src.find(stub, at)
            if found < 0:
                raise ValueError(f"cell {i}: the stub of {plan.labels[i]} is not in the "
                                 "student edition")
            body = r.body
            src = src[:found] + body + src[found + len(stub):]
            at = found + len(body)
        cell["source"] = src
    return out


# --- leaks ----------------------------------------------------------------------------------

_SUPER = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺", "0123456789-+")
_NUMBER = re.compile(
    r"(?<![\w.])(?P<mant>\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+\.\d*|\.\d+|\d+)"
    r"(?:\s*[eE]\s*(?P<e1>[-+−]?\d+)"
    r"|\s*(?:[·×*]|\\cdot|\\times)\s*10\s*(?:\^|\*\*)\s*\{?\s*(?P<e2>[-+−]?\d+)\s*\}?"
    r"|\s*(?:[·×*]|\\cdot|\\times)\s*10(?P<e3>[⁻⁺]?[⁰¹²³⁴⁵⁶⁷⁸⁹]+))?")
#: Numbers with fewer significant figures than this are not searched for: "15", "0.49" and
#: "2 %" are everywhere. Three figures is how a report or a prose line rounds a result.
MIN_FIGURES = 3


@dataclass(frozen=True)
class Leak:
    """A key's value found in a notebook: ``text`` at ``where`` matches ``key``."""

    key: str
    text: str
    where: str


def _figures(mant: str) -> int:
    digits = mant.replace(",", "")
    if "." in digits:
        return len(digits.replace(".", "").lstrip("0"))
    return len(digits.lstrip("0").rstrip("0"))


def number_renderings(text: str):
    """``(text, value, significant figures)`` of every number written in ``text``.

    Reads ``1.34e-3``, ``1.34·10⁻³``, ``1.34 \\times 10^{-3}``, ``23,500`` and plain forms.
    """
    for m in _NUMBER.finditer(text):
        mant = m.group("mant")
        exp = m.group("e1") or m.group("e2") or (m.group("e3") or "").translate(_SUPER) or "0"
        try:
            value = float(mant.replace(",", "")) * 10.0 ** int(exp.replace("−", "-"))
        except (ValueError, OverflowError):
            continue
        yield m.group(0), value, _figures(mant)


def _key_numbers(answer) -> list[float]:
    from .answers import handout_value

    def flat(v):
        if isinstance(v, list):
            for x in v:
                yield from flat(x)
        elif isinstance(v, dict):
            yield from flat(v["re"])
            yield from flat(v["im"])
        elif isinstance(v, (int, float)) and math.isfinite(v) and v != 0:
            yield abs(float(v))

    values = [answer.value, handout_value(answer.value, answer.unit, answer.handout_unit)[0]]
    values += [a["value"] for a in answer.alternatives]
    return sorted(set(x for v in values for x in flat(v)))


def find_leaks(nb, answers: Iterable) -> list[Leak]:
    """The values of the *to find* keys in ``answers`` that ``nb`` shows anywhere.

    Every number written with at least :data:`MIN_FIGURES` significant figures in a cell's
    source, outputs, attachments or metadata, or in the notebook's metadata, is compared with
    each key value (SI, the handout's units, accepted readings; sign ignored) rounded to the
    same number of figures. Keys recorded ``given=True`` are skipped.
    """
    targets = [(a.key, x) for a in answers if not a.given for x in _key_numbers(a)]
    places = [("notebook metadata", json.dumps(nb.get("metadata", {}), ensure_ascii=False))]
    for i, cell in enumerate(nb["cells"]):
        places.append((f"cell {i} source", cell["source"]))
        rest = {k: cell.get(k) for k in ("outputs", "attachments", "metadata") if cell.get(k)}
        if rest:
            places.append((f"cell {i} outputs/metadata", json.dumps(rest, ensure_ascii=False)))
    leaks = []
    for where, text in places:
        for shown, value, figures in number_renderings(text):
            if figures < MIN_FIGURES or figures > 15:
                continue
            for key, x in targets:
                if abs(float(f"{x:.{figures - 1}e}") - value) <= 1e-9 * value:
                    leaks.append(Leak(key, shown, where))
    return leaks


def write_student_editions(notebooks: Iterable[Path], out_dir: Path) -> list[Path]:
    """Write the student edition of each notebook into ``out_dir`` (same file names)."""
    import nbformat

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        try:
            edition = student_edition(nb, source_name=path.name)
        except MarkupError as exc:
            raise MarkupError(f"{path.name}: {exc}") from None
        target = out_dir / path.name
        nbformat.write(edition, target)
        written.append(target)
    return written
