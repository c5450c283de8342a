"""Reading and checking the solution markup of a notebook (nbgrader's).

The convention, in full, is in :mod:`handson_lab.student`, which makes the student edition from
it. In short: code answers between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` lines in cells
with nbgrader solution metadata (:func:`solution_metadata`), prose answers in Markdown cells with
nbgrader answer metadata and points (:func:`answer_metadata`), a grade id per marked cell that
names its exercise (``m1-prelab-3``, ``m1-prelab-3-check``). :func:`check_markup` applies
nbgrader's rules (its cell metadata schema, version 3) and this course's.

See Also
--------
handson_lab.student : the student edition.
"""

from __future__ import annotations

import ast
import re
import textwrap
from dataclasses import dataclass

__all__ = ["BEGIN", "END", "MarkupError", "Region", "solution_metadata", "answer_metadata",
           "exercise_of", "nbgrader_meta", "regions", "strip_markers", "check_markup",
           "prose_answers", "parse_code", "bound_names", "read_names", "is_record_call",
           "RECORDERS"]

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
_GRADE_ID = re.compile(r"^(m[1-6])-(prelab|lab)-(\d+)(?:-[A-Za-z0-9_]+)?$")
_NBGRADER_REQUIRED = {"schema_version": int, "grade": bool, "locked": bool, "solution": bool}


class MarkupError(ValueError):
    """The solution markup of a notebook cannot be read; the message names the cell."""


# --- markup ---------------------------------------------------------------------------------

def solution_metadata(grade_id: str) -> dict:
    """nbgrader metadata of a code cell holding a solution region (``grade_id`` as above)."""
    exercise_of(grade_id)
    return {"nbgrader": {"solution": True, "grade": False, "locked": False, "task": False,
                         "grade_id": grade_id, "schema_version": 3}}


def answer_metadata(grade_id: str, points: float) -> dict:
    """nbgrader metadata of a Markdown answer cell worth ``points``, graded by hand."""
    exercise_of(grade_id)
    return {"nbgrader": {"solution": True, "grade": True, "locked": False, "task": False,
                         "grade_id": grade_id, "points": points, "schema_version": 3}}


def exercise_of(grade_id: str) -> tuple[str, str]:
    """``("m1", "pre-lab 3")`` for ``"m1-prelab-3"`` (or ``"m1-prelab-3-check"``)."""
    m = _GRADE_ID.match(grade_id or "")
    if not m:
        raise MarkupError(f"grade id {grade_id!r} is not like 'm1-prelab-3' or 'm1-lab-2-b'")
    return m.group(1), f"{'pre-lab' if m.group(2) == 'prelab' else 'lab'} {int(m.group(3))}"


def nbgrader_meta(cell) -> dict:
    """A cell's nbgrader metadata (``{}`` if it has none)."""
    return cell.get("metadata", {}).get("nbgrader", {}) or {}


@dataclass(frozen=True)
class Region:
    """One solution region of a cell.

    Attributes
    ----------
    start, end : int
        Line numbers (0-based) of the BEGIN and END lines; for a whole-cell answer, the first
        answer line and one past the last, with ``marked`` False.
    indent : str
        Indentation of the BEGIN line, which the stub keeps.
    body : str
        The solution lines between the markers.
    task : str
        The comment lines directly above the region, without ``#``.
    marked : bool
        Whether the region has marker lines (False: the whole cell is the answer).
    """

    start: int
    end: int
    indent: str
    body: str
    task: str
    marked: bool = True


def _task_above(lines: list[str], start: int) -> str:
    task: list[str] = []
    i = start - 1
    while i >= 0 and lines[i].lstrip().startswith("#") and not lines[i].lstrip().startswith(
            "###"):
        task.insert(0, lines[i].strip().lstrip("#").strip())
        i -= 1
    return " ".join(t for t in task if t)


def regions(cell, index: int | None = None) -> list[Region]:
    """The solution regions of ``cell`` in order (a whole-cell answer is one region)."""
    where = f"cell {index}" if index is not None else "cell"
    lines = cell["source"].split("\n")
    found: list[Region] = []
    start = None
    for i, line in enumerate(lines):
        if line.strip() == BEGIN:
            if start is not None:
                raise MarkupError(f"{where}: nested {BEGIN!r} (line {i + 1})")
            start = i
        elif line.strip() == END:
            if start is None:
                raise MarkupError(f"{where}: {END!r} without {BEGIN!r} (line {i + 1})")
            indent = lines[start][:len(lines[start]) - len(lines[start].lstrip())]
            found.append(Region(start, i, indent, "\n".join(lines[start + 1:i]),
                                _task_above(lines, start)))
            start = None
    if start is not None:
        raise MarkupError(f"{where}: {BEGIN!r} (line {start + 1}) has no {END!r}")
    if not found and nbgrader_meta(cell).get("solution"):
        first = 0
        while cell["cell_type"] == "code" and first < len(lines) and (
                lines[first].lstrip().startswith("#") or not lines[first].strip()):
            first += 1
        found.append(Region(first, len(lines), "", "\n".join(lines[first:]),
                            _task_above(lines, first), marked=False))
    return found


def strip_markers(cell) -> str:
    """A cell's source without its BEGIN/END SOLUTION lines: the solution as a student's."""
    return "\n".join(line for line in cell["source"].split("\n")
                     if line.strip() not in (BEGIN, END))


def check_markup(nb, module: str | None = None) -> list[str]:
    """What is wrong with the markup of solution notebook ``nb``, as sentences (empty: fine).

    Checks nbgrader's rules (its cell metadata schema, version 3: required fields, grade ids
    unique and of ``[A-Za-z0-9_-]``, Markdown graded cells also solution cells, points on graded
    cells, solution regions only in solution cells) and this module's: grade ids name an
    exercise of ``module``, regions hold whole statements, ``record(...)`` stays outside them.
    """
    problems: list[str] = []
    seen: set[str] = set()
    for i, cell in enumerate(nb["cells"]):
        meta = nbgrader_meta(cell)
        try:
            regs = regions(cell, i)
        except MarkupError as exc:
            problems.append(str(exc))
            continue
        if not meta:
            if any(r.marked for r in regs):
                problems.append(f"cell {i}: a solution region in a cell without nbgrader "
                                "solution metadata (nbgrader refuses it)")
            continue
        for name, typ in _NBGRADER_REQUIRED.items():
            if not isinstance(meta.get(name), typ):
                problems.append(f"cell {i}: nbgrader metadata needs {name!r} ({typ.__name__})")
        if meta.get("schema_version") != 3:
            problems.append(f"cell {i}: nbgrader schema_version must be 3")
        gid = meta.get("grade_id", "")
        try:
            mod, _ = exercise_of(gid)
            if module and mod != module:
                problems.append(f"cell {i}: grade id {gid!r} is not of module {module}")
        except MarkupError as exc:
            problems.append(f"cell {i}: {exc}")
        if gid in seen:
            problems.append(f"cell {i}: grade id {gid!r} is used twice (nbgrader wants it once)")
        seen.add(gid)
        if meta.get("grade") and not isinstance(meta.get("points"), (int, float)):
            problems.append(f"cell {i}: graded cell {gid!r} has no points")
        if cell["cell_type"] == "markdown" and bool(meta.get("grade")) != bool(
                meta.get("solution")):
            problems.append(f"cell {i}: a Markdown answer cell needs both solution and grade")
        if cell["cell_type"] == "code" and meta.get("grade"):
            problems.append(f"cell {i}: grade on a code cell (nbgrader's autograder tests are "
                            "not used here: the recorded values are graded)")
        if cell["cell_type"] == "code" and meta.get("solution"):
            for r in regs:
                if parse_code(textwrap.dedent(r.body)) is None:
                    problems.append(f"cell {i}: the region at line {r.start + 1} is not whole "
                                    "Python statements")
                if re.search(r"\brecord(_tf)?\s*\(", r.body):
                    problems.append(f"cell {i}: record(...) inside a solution region (keep it "
                                    "visible, after the region)")
    return problems


def prose_answers(nb):
    """The Markdown answer cells of ``nb`` as :class:`handson_lab.answers.ByHand` items."""
    from .answers import ByHand

    found = []
    for cell in nb["cells"]:
        meta = nbgrader_meta(cell)
        if cell["cell_type"] == "markdown" and meta.get("solution") and meta.get("grade"):
            module, exercise = exercise_of(meta.get("grade_id", ""))
            found.append(ByHand(module, meta["grade_id"], exercise,
                                float(meta.get("points", 0))))
    return found


# --- reading Python -------------------------------------------------------------------------

def _mask_magics(src: str) -> str:
    """``src`` with IPython magic and shell lines turned into comments of the same length."""
    out = []
    for line in src.split("\n"):
        stripped = line.lstrip()
        if stripped[:1] in ("%", "!"):
            line = line[:len(line) - len(stripped)] + "#" + stripped[1:]
        out.append(line)
    return "\n".join(out)


def parse_code(src: str):
    """The AST of a code cell (magics read as comments), or ``None`` if it is not Python."""
    try:
        return ast.parse(_mask_magics(src))
    except SyntaxError:
        return None


class _Bound(ast.NodeVisitor):
    """Names a piece of code binds in its own scope (not inside functions or classes)."""

    def __init__(self):
        self.names: list[str] = []

    def _add(self, name):
        if name not in self.names:
            self.names.append(name)

    def visit_Name(self, node):
        if isinstance(node.ctx, (ast.Store, ast.Del)):
            self._add(node.id)

    def visit_FunctionDef(self, node):
        self._add(node.name)
        for d in node.decorator_list:
            self.visit(d)

    visit_AsyncFunctionDef = visit_ClassDef = visit_FunctionDef

    def visit_Lambda(self, node):
        pass

    def visit_ListComp(self, node):  # comprehension variables are local to it
        pass

    visit_SetComp = visit_DictComp = visit_GeneratorExp = visit_ListComp

    def visit_Import(self, node):
        for alias in node.names:
            self._add(alias.asname or alias.name.split(".")[0])

    visit_ImportFrom = visit_Import

    def visit_ExceptHandler(self, node):
        if node.name:
            self._add(node.name)
        self.generic_visit(node)


def bound_names(node) -> list[str]:
    """Names a statement (or module) binds in its own scope, in order of appearance."""
    v = _Bound()
    if isinstance(node, ast.Module):
        for stmt in node.body:
            v.visit(stmt)
    else:
        v.visit(node)
    return v.names


#: The functions that record answers (:mod:`handson_lab.answers`).
RECORDERS = ("record", "record_tf")


def is_record_call(node) -> bool:
    """Whether ``node`` is a call ``record(...)``, ``record_tf(...)`` or ``answers.record(...)``."""
    return isinstance(node, ast.Call) and (getattr(node.func, "id", None) in RECORDERS
                                           or getattr(node.func, "attr", None) in RECORDERS)


def read_names(node) -> set[str]:
    """Names ``node`` reads from outside itself, as Python evaluates it.

    A name counts when it is read before ``node`` binds it (``x = x + 1`` reads ``x``; ``for k
    in ks: f(k)`` does not read ``k``), and a function's, lambda's, class's or comprehension's
    names count unless they are its own (parameters, names it assigns, loop variables). The
    instructor-only arguments of ``record`` calls are not counted.
    """
    reads: set[str] = set()
    _Reads(reads, set()).visit(node)
    return reads


class _Reads(ast.NodeVisitor):
    """Collects free reads in evaluation order; ``stored`` holds what this scope bound so far."""

    def __init__(self, reads: set[str], stored: set[str]):
        self.reads, self.stored = reads, stored

    def _scope(self, body_nodes, own: set[str]):
        inner: set[str] = set()
        sub = _Reads(inner, set(own))
        for n in body_nodes:
            sub.visit(n)
        self.reads |= {x for x in inner if x not in own and x not in self.stored}

    def visit_Name(self, node):
        if isinstance(node.ctx, ast.Load):
            if node.id not in self.stored:
                self.reads.add(node.id)
        else:
            self.stored.add(node.id)

    def visit_Call(self, node):
        self.visit(node.func)
        args = list(node.args) + list(node.keywords)
        if is_record_call(node):
            args = [a for a in args
                    if not (isinstance(a, ast.keyword) and a.arg in _grading_arguments())]
        for a in args:
            self.visit(a)

    def visit_Assign(self, node):
        self.visit(node.value)
        for t in node.targets:
            self.visit(t)

    def visit_AugAssign(self, node):
        if isinstance(node.target, ast.Name) and node.target.id not in self.stored:
            self.reads.add(node.target.id)
        self.visit(node.value)
        self.visit(node.target)

    def visit_AnnAssign(self, node):
        if node.value is not None:
            self.visit(node.value)
        self.visit(node.annotation)
        self.visit(node.target)

    def visit_NamedExpr(self, node):
        self.visit(node.value)
        self.visit(node.target)

    def visit_For(self, node):
        self.visit(node.iter)
        self.visit(node.target)
        for n in node.body + node.orelse:
            self.visit(n)

    visit_AsyncFor = visit_For

    def _function(self, node, body):
        args = node.args
        for d in list(args.defaults) + [d for d in args.kw_defaults if d is not None]:
            self.visit(d)
        own = {a.arg for a in args.posonlyargs + args.args + args.kwonlyargs}
        own |= {a.arg for a in (args.vararg, args.kwarg) if a is not None}
        stmts = body if isinstance(body, list) else [body]
        declared = {n for s in stmts for x in ast.walk(s)
                    if isinstance(x, (ast.Global, ast.Nonlocal)) for n in x.names}
        for s in stmts:
            own |= set(bound_names(s)) if not isinstance(body, ast.expr) else set()
        self._scope(stmts, own - declared)

    def visit_FunctionDef(self, node):
        for d in node.decorator_list:
            self.visit(d)
        if node.returns is not None:
            self.visit(node.returns)
        self._function(node, node.body)
        self.stored.add(node.name)

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_Lambda(self, node):
        self._function(node, node.body)

    def visit_ClassDef(self, node):
        for n in node.decorator_list + node.bases + [k.value for k in node.keywords]:
            self.visit(n)
        own = {x for s in node.body for x in bound_names(s)}
        self._scope(node.body, own)
        self.stored.add(node.name)

    def _comprehension(self, node, elements):
        first, *rest = node.generators
        self.visit(first.iter)  # evaluated in the enclosing scope
        own = {x.id for g in node.generators for x in ast.walk(g.target)
               if isinstance(x, ast.Name)}
        parts = [first.target, *first.ifs]
        for g in rest:
            parts += [g.iter, g.target, *g.ifs]
        self._scope(parts + elements, own)

    def visit_ListComp(self, node):
        self._comprehension(node, [node.elt])

    visit_SetComp = visit_GeneratorExp = visit_ListComp

    def visit_DictComp(self, node):
        self._comprehension(node, [node.key, node.value])

    def visit_Import(self, node):
        for alias in node.names:
            self.stored.add(alias.asname or alias.name.split(".")[0])

    visit_ImportFrom = visit_Import

    def visit_ExceptHandler(self, node):
        if node.type is not None:
            self.visit(node.type)
        if node.name:
            self.stored.add(node.name)
        for n in node.body:
            self.visit(n)


def _grading_arguments():
    from .answers import GRADING_ARGUMENTS

    return GRADING_ARGUMENTS
