"""Recorded results and the instructors' answer key.

In a solution notebook, ``record("m1.J_eq", J_eq, unit="kg*m^2", note="...")`` shows the result
and registers it. ``handson-lab key`` executes the solution notebooks and writes every recorded
result as ``answer-key.json``, ``answer-key.md`` and ``answer-key.csv`` (key, exercise, value,
unit, note): what pre-lab reports are graded against.

Values are SI. Numbers, lists of numbers (polynomial coefficients, highest power first) and
complex numbers (poles) are accepted; in JSON a complex number is ``{"re": .., "im": ..}`` and an
infinite value is the string ``"inf"`` (JSON has no infinity). :func:`load_key` undoes both.
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

__all__ = ["Answer", "record", "recorded", "clear", "write_key", "load_key",
           "EXPECTED_KEYS", "missing_keys", "ANSWERS_ENV"]

#: When set, :func:`record` also appends each result to this file (JSON lines); the key command
#: sets it for the notebooks it executes.
ANSWERS_ENV = "HANDSON_LAB_ANSWERS"

_KEY = re.compile(r"^m[1-6](\.[A-Za-z0-9_]+)+$")

#: The keys each module's notebook must record: the answer key's contract with instructors.
EXPECTED_KEYS: dict[str, tuple[str, ...]] = {
    "m1": (
        "m1.J_eq", "m1.tau_e", "m1.tau_m",
        "m1.G_full.num", "m1.G_full.den", "m1.G_full.poles",
        "m1.G_reduced.num", "m1.G_reduced.den", "m1.G_reduced.poles",
        "m1.p.Kp_limit_full", "m1.p.Kp_limit_reduced",
        "m1.pd.Kp", "m1.pd.Kd", "m1.pd.bandwidth", "m1.pd.overshoot",
        "m1.lab.Kp", "m1.lab.Kd", "m1.lab.Kp_limit", "m1.lab.bandwidth",
    ),
    "m2": (
        "m2.k2", "m2.G_a.num", "m2.G_a.den", "m2.G_p.num", "m2.G_p.den",
        "m2.collocated.Kp_limit", "m2.noncollocated.Kp_limit",
        "m2.noncollocated.pd.zero", "m2.noncollocated.pd.K_limit",
        "m2.force.G.num", "m2.force.G.den", "m2.force.Kp_limit",
        "m2.lab.Kp_chatter", "m2.lab.position_Kp_limit",
    ),
    "m3": (
        "m3.I", "m3.kfc", "m3.kfc_torsional", "m3.force.Kp_limit", "m3.limit_ratio",
        "m3.lab.Kp_chatter_stiff", "m3.lab.Kp_chatter_compliant", "m3.lab.kfc_estimated",
        "m3.lab.kfc_analytic",
    ),
}


@dataclass(frozen=True)
class Answer:
    """One recorded result. ``value`` is JSON-ready (see the module docstring)."""

    key: str
    value: Any
    unit: str
    note: str
    exercise: str


_RECORDS: dict[str, Answer] = {}


def _encode(value):
    """A JSON-ready copy of ``value``; raises ValueError for NaN and for non-numbers."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        raise ValueError("record a number, not a bool")
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            raise ValueError("value is NaN")
        return "inf" if v == math.inf else "-inf" if v == -math.inf else v
    if isinstance(value, numbers.Complex):
        c = complex(value)
        if c.imag == 0:
            return _encode(c.real)
        return {"re": _encode(c.real), "im": _encode(c.imag)}
    if hasattr(value, "evalf"):  # a SymPy number
        try:
            return _encode(complex(value))
        except TypeError:
            raise ValueError(f"symbolic value {value} has free symbols; substitute first") \
                from None
    raise ValueError(f"cannot record {type(value).__name__} {value!r}: give a number or a list")


def _decode(value):
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if isinstance(value, dict) and set(value) == {"re", "im"}:
        return complex(_decode(value["re"]), _decode(value["im"]))
    if value == "inf":
        return math.inf
    if value == "-inf":
        return -math.inf
    return value


def _exercise_from_key(key: str) -> str:
    return f"Module {key[1]}"


def _fmt(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        re_, im = v["re"], v["im"]
        return f"{_fmt(re_)}{'+' if not str(_fmt(im)).startswith('-') else ''}{_fmt(im)}j"
    if isinstance(v, str):
        return "∞" if v == "inf" else "−∞"
    if isinstance(v, int):
        return str(v)
    return f"{v:.6g}"


def record(key: str, value, *, unit: str, note: str = "", exercise: str | None = None,
           show: bool = True) -> None:
    """Register a result under ``key`` and show it in the notebook.

    Parameters
    ----------
    key : str
        ``m<module>.<name>[.<name>...]``, for example ``"m1.pd.Kp"``.
    value : number, complex, or list of them
        In SI units.
    unit : str
        The SI unit of ``value`` ("-" for a pure number).
    note : str
        What the grader should know (a reading, a convention).
    exercise : str, optional
        Where in the handout the result belongs, e.g. ``"pre-lab 6"``.

    Recording the same key again replaces the earlier value (re-running a cell is normal).
    """
    if not isinstance(key, str) or not _KEY.match(key):
        raise ValueError(f"answer key {key!r} must look like 'm1.name' or 'm1.group.name'")
    if not isinstance(unit, str) or not unit:
        raise ValueError(f"answer {key!r}: unit must be a non-empty string ('-' if none)")
    try:
        encoded = _encode(value)
    except ValueError as exc:
        raise ValueError(f"answer {key!r}: {exc}") from None
    ans = Answer(key, encoded, unit, note, exercise or _exercise_from_key(key))
    _RECORDS[key] = ans
    path = os.environ.get(ANSWERS_ENV)
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(asdict(ans)) + "\n")
    if show:
        _show(ans)


def _show(ans: Answer) -> None:
    text = f"{ans.key} = {_fmt(ans.value)} {ans.unit}" + (f"   ({ans.note})" if ans.note else "")
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display
    except ImportError:  # plain Python without IPython
        print(text)
        return
    if get_ipython() is None:
        print(text)
        return
    note = f" — {ans.note}" if ans.note else ""
    display(Markdown(f"**`{ans.key}`** = `{_fmt(ans.value)}` {ans.unit}{note}"))


def recorded() -> list[Answer]:
    """The results recorded in this session, in recording order."""
    return list(_RECORDS.values())


def clear() -> None:
    """Forget the results recorded in this session."""
    _RECORDS.clear()


def missing_keys(answers: Iterable[Answer], modules: Iterable[str] | None = None) -> list[str]:
    """Expected keys (see :data:`EXPECTED_KEYS`) that ``answers`` lacks, for ``modules``."""
    have = {a.key for a in answers}
    modules = EXPECTED_KEYS if modules is None else modules
    return [k for m in modules for k in EXPECTED_KEYS.get(m, ()) if k not in have]


def _markdown(answers: list[Answer]) -> str:
    rows = ["| key | exercise | value | unit | note |", "|---|---|---|---|---|"]
    for a in answers:
        cells = [f"`{a.key}`", a.exercise, _fmt(a.value), a.unit, a.note]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "# HandsOn-SEA answer key\n\nValues in SI units.\n\n" + "\n".join(rows) + "\n"


def write_key(answers: Iterable[Answer], out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write the answer key as JSON, Markdown and CSV into ``out_dir``; return the paths."""
    answers = sorted(answers, key=lambda a: a.key)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "answer-key.json", "md": out / "answer-key.md",
             "csv": out / "answer-key.csv"}
    paths["json"].write_text(json.dumps([asdict(a) for a in answers], indent=2) + "\n",
                             encoding="utf-8")
    paths["md"].write_text(_markdown(answers), encoding="utf-8")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["key", "exercise", "value", "unit", "note"])
    for a in answers:
        w.writerow([a.key, a.exercise, json.dumps(a.value), a.unit, a.note])
    paths["csv"].write_text(buf.getvalue(), encoding="utf-8")
    return paths


def load_key(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``answer-key.json`` back as ``{key: value}`` with complex and inf restored."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    return {d["key"]: _decode(d["value"]) for d in data}
