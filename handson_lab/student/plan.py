"""Following each exercise's results through a solution notebook, cell by cell.

What the student edition needs to know about the dependencies between exercises: which names a
stub's code must define, which cells need an earlier exercise, and which names stand for "not
computed yet" until it is done.

See Also
--------
handson_lab.student : the student edition made from this plan.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from typing import Iterable

from ..markup import (Region, bound_names, exercise_of, nbgrader_meta, parse_code, read_names,
                      regions)

__all__ = ["exercises_text"]


@dataclass
class _Stub:
    """What one stub says: the names the student's code must define."""

    define: list[str]              # what the exercise's code must define (visible code reads it)


@dataclass
class _Plan:
    """What the student edition needs: stubs, placeholders, dependency notes."""

    labels: dict[int, str]                 # cell -> exercise label of its grade id
    stubs: dict[tuple[int, int], _Stub]    # (cell, region) -> its stub
    needs: dict[int, dict[str, list[str]]]  # cell -> {exercise: [names]}
    placeholders: dict[str, list[str]]     # exercises to do first -> names, in handout order

    def stub(self, i: int, k: int) -> _Stub:
        return self.stubs.get((i, k), _Stub([]))


def _plan(nb) -> _Plan:
    """Follow each exercise's results through the notebook (names, in cell order).

    A name is *tainted* by an exercise when a region of it binds the name, or visible code binds
    it from tainted names, or after a region or a tainted read in the same cell (where the cell
    stops when the exercise is not done). A cell
    *needs* an exercise when it reads a name that exercise tainted before binding it itself.
    Placeholders stand for a region's names that later code reads and for the names an exercise
    taints downstream that nothing bound before its first region; they are bound before any
    exercise (the placeholder cell), so that whatever the notebook computes replaces them. Names
    that only feed the instructor's arguments (``alternatives=...``) are left out: the student's
    code does not need them.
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
    visible_free: list[set[str]] = [set() for _ in range(n)]
    for i, stmts in stmts_of.items():
        own = labels.get(i)
        local: set[str] = set()
        stopped: set[str] = set()  # a statement that reads a placeholder stops the cell there
        dep: dict[str, set[str]] = {}  # name -> the earlier exercises it needs
        for k, bound, loads, line, late in stmts:
            if k is not None and bound and not set(bound) & needed:
                loads = set()  # computes only what the instructor's arguments use
            for name in loads - local:
                free[i].add(name)
                if k is None:
                    visible_free[i].add(name)
                first = set(taint.get(name, ())) - {own}
                if first:
                    dep.setdefault(name, set()).update(first)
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
            groups: dict[frozenset, list[str]] = {}
            for name in sorted(dep):
                groups.setdefault(frozenset(dep[name]), []).append(name)
            needs[i] = {exercises_text(t): groups[t] for t in sorted(groups, key=_group_rank)}
    # names read from cell i on: by the student's visible code, and freely by any needed code
    later_visible, later_any = [set() for _ in range(n + 1)], [set() for _ in range(n + 1)]
    for i in reversed(range(n)):
        later_visible[i] = later_visible[i + 1] | visible_free[i]
        later_any[i] = later_any[i + 1] | free[i]

    stubs: dict[tuple[int, int], _Stub] = {}
    first_stub: dict[str, tuple[int, int]] = {}
    placeholders: dict[frozenset, list[str]] = {}
    placed: set[str] = set()

    def place(exercises, name):
        if name not in placed:
            placed.add(name)
            placeholders.setdefault(frozenset(exercises), []).append(name)

    for i in sorted(regs_of):
        first_stub.setdefault(labels[i], (i, regs_of[i][0].start + 1))
        for k, names in enumerate(region_names[i]):
            after = later_any[i + 1] | visible[i] | {
                x for kk, b, lo, _, _ in stmts_of.get(i, []) if kk is not None and kk > k
                for x in lo}
            for x in names:
                if x in after and x in needed:
                    place({labels[i]}, x)
            define = [x for x in names if x in visible[i] | later_visible[i + 1]]
            stubs[(i, k)] = _Stub(define)
    for name, (ci, line, t) in sorted(tainted_at.items(), key=lambda kv: kv[1][:2]):
        if name not in later_any[ci + 1] or name not in needed:
            continue  # nothing after its cell uses it
        stubbed = [first_stub[ex] for ex in t if ex in first_stub]
        if not stubbed or first_bound[name] < min(stubbed):
            continue  # bound before any of its exercises: that value stands until rebound
        place(t, name)
    order = sorted(placeholders, key=_group_rank)
    return _Plan(labels, stubs, needs, {exercises_text(t): placeholders[t] for t in order})


def _group_rank(exercises) -> tuple:
    """Handout order of the last exercise a group of names needs; single exercises first."""
    ranks = sorted(map(_rank, exercises))
    return ranks[-1], len(ranks), ranks


def _rank(exercise: str) -> tuple:
    from ..answers import exercise_rank

    return exercise_rank("", exercise)


def exercises_text(exercises: Iterable[str]) -> str:
    """``"pre-lab 3, 4 and lab 1"`` for ``{"lab 1", "pre-lab 4", "pre-lab 3"}``."""
    parts, kind = [], None
    for ex in sorted(exercises, key=_rank):
        word, _, number = ex.rpartition(" ")
        parts.append(number if word == kind and word else ex)
        kind = word
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
