"""Recorded results and the instructors' answer key.

In a solution notebook, ``record("m1.J_eq", J_eq, unit="kg*m^2", note="...")`` shows the result
and registers it. ``handson-lab key`` executes the solution notebooks and writes every recorded
result as ``answer-key.json``, ``answer-key.md`` and ``answer-key.csv``: what pre-lab reports are
graded against, listed in the order of the handout's exercises.

Values are SI. Numbers, lists of numbers (polynomial coefficients, highest power first) and
complex numbers (poles) are accepted; in JSON a complex number is ``{"re": .., "im": ..}`` and an
infinite value is the string ``"inf"`` (JSON has no infinity). :func:`load_key` undoes both.

What grading needs is recorded where the notebook computes it: a tolerance (``rtol``,
``atol``, and ``factor`` for a value known only to within a factor, like a gain found on a
geometric grid), the points, the other readings of the handout that are accepted
(``alternatives={"Jg reflected through rg^2": J_b}``), and whether the value is *given* (stated
in the handout or set as a parameter, like a 15 rad/s target, so that finding it in the student
edition is no leak). A submission's own ``record`` calls are data only: the grader
(:mod:`handson_lab.grading`) uses their key and value and nothing else.

The key file (``answer-key.json``) is an object::

    {"format": "handson-lab answer key 2",
     "answers": [{"key", "exercise", "value", "unit", "handout_value", "handout_unit",
                  "note", "rtol", "atol", "factor", "points", "given",
                  "alternatives": [{"reading", "value"}]}, ...],
     "by_hand": [{"module", "grade_id", "exercise", "points"}, ...]}

``answers`` is in handout order; ``by_hand`` lists the prose answers (nbgrader Markdown answer
cells of the solution notebooks, see :mod:`handson_lab.student`), which a person grades.
:func:`read_key` reads this and the older plain list of answers.
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import os
import re
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Iterable

import numpy as np

__all__ = ["Answer", "ByHand", "record", "recorded", "clear", "write_key", "load_key",
           "read_key", "handout_order", "handout_value", "exercise_rank", "EXPECTED_KEYS",
           "missing_keys", "record_tf",
           "ANSWERS_ENV", "DEFAULT_RTOL", "KEY_FORMAT", "GRADING_ARGUMENTS", "KEY_PATTERN"]

#: When set, :func:`record` also appends each result to this file (JSON lines); the key command
#: and the grader set it for the notebooks they execute.
ANSWERS_ENV = "HANDSON_LAB_ANSWERS"

#: Default relative tolerance: three significant figures, as a report gives a number.
DEFAULT_RTOL = 1e-2

#: The ``format`` field of the key file this module writes.
KEY_FORMAT = "handson-lab answer key 2"

#: Arguments of :func:`record` that are for the instructor only: the student edition drops them.
GRADING_ARGUMENTS = ("note", "alternatives", "rtol", "atol", "factor", "points", "given")

#: What a key looks like: ``m<module>.<name>[.<name>...]``.
KEY_PATTERN = re.compile(r"^m[1-6](\.[A-Za-z0-9_]+)+$")
_KEY = KEY_PATTERN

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
        "m3.lab.kfc_analytic", "m3.lab.kfc_as_built",
    ),
    "m4": ("m4.Jh", "m4.k_sensor", "m4.locked.wn", "m4.locked.zeta", "m4.locked.bandwidth", "m4.Zout.free.num", "m4.Zout.free.den", "m4.Zout.controlled.num", "m4.Zout.controlled.den", "m4.Zout.high_frequency_stiffness", "m4.lab.Zout.on", "m4.lab.Zout.off", "m4.lab.ripple"),
    "m5": ("m5.cascade.velocity_bandwidth", "m5.cascade.force_bandwidth", "m5.wall.stiffness", "m5.wall.stiffness_ratio", "m5.backdrive.Kf_limit", "m5.lab.backdrive.Kf_limit", "m5.lab.wall.max_stiffness", "m5.msd.wn", "m5.msd.zeta", "m5.msd.wn_rendered"),
    "m6": (
        "m6.bw.small", "m6.position_bw", "m6.bw.medium", "m6.decrease.medium",
        "m6.bw.large", "m6.decrease.large", "m6.slew_bound",
    ),
}

#: SI unit -> the unit the handout prints such values in (a key of ``params.UNITS``, or a power
#: of one, "mm^4"). Units not listed are printed in SI by the handout too.
_HANDOUT_UNIT = {
    "kg*m^2": "gr-cm^2", "s": "ms", "N*m/rad": "N-mm/rad", "N*m*s/rad": "N-mm-s/rad",
    "N*m/A": "mN-m/A", "H": "mH", "m": "mm", "m^4": "mm^4", "Pa": "N/mm^2",
}


@dataclass(frozen=True)
class Answer:
    """One recorded result. ``value`` and the alternatives' values are JSON-ready.

    Attributes
    ----------
    key, value, unit, note, exercise :
        See :func:`record`.
    rtol, atol : float
        A value ``got`` passes if ``|got - value| <= atol + rtol * |value|`` (element-wise for
        lists; see :func:`handson_lab.grading.compare`).
    factor : float
        A real value of the same sign also passes within this factor: ``value / factor <= got
        <= value * factor`` (1: no such tolerance).
    points : float
        What the key is worth.
    given : bool
        The value is stated in the handout or set as a parameter: not searched for as a leak.
    alternatives : tuple of dict
        ``{"reading": str, "value": ...}``: other accepted readings of the handout.
    handout_unit : str
        The unit the handout would print it in ("" for the SI unit itself).
    """

    key: str
    value: Any
    unit: str
    note: str
    exercise: str
    rtol: float = DEFAULT_RTOL
    atol: float = 0.0
    factor: float = 1.0
    points: float = 1.0
    given: bool = False
    alternatives: tuple = ()
    handout_unit: str = ""

    @classmethod
    def from_dict(cls, d: dict) -> "Answer":
        """An answer from its JSON form, ignoring fields this version does not know."""
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if k in known}
        d["alternatives"] = tuple(d.get("alternatives") or ())
        return cls(**d)

    @property
    def module(self) -> str:
        """``"m1"`` for ``"m1.J_eq"``."""
        return self.key.split(".", 1)[0]


@dataclass(frozen=True)
class ByHand:
    """A prose answer that a person grades: a Markdown answer cell of a solution notebook."""

    module: str
    grade_id: str
    exercise: str
    points: float


_RECORDS: dict[str, Answer] = {}


def _encode(value):
    """A JSON-ready copy of ``value``; raises ValueError for NaN and for non-numbers."""
    if getattr(type(value), "_handson_unsolved", False):  # a student-edition placeholder
        raise NotImplementedError(value.message)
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


def _unit_factor(unit: str) -> float:
    """Factor from ``unit`` to SI, from ``params.UNITS`` (powers like "mm^4" included)."""
    from .params import UNITS

    if unit in UNITS:
        return UNITS[unit][0]
    base, _, power = unit.rpartition("^")
    if base in UNITS and power.isdigit():
        return UNITS[base][0] ** int(power)
    raise ValueError(f"unknown unit {unit!r}")


def handout_value(value, unit: str, handout_unit: str = ""):
    """``(value, unit)`` in the handout's unit for an SI ``value`` (JSON-ready, as recorded).

    ``handout_unit`` defaults to the unit the handout prints such values in ("gr-cm^2" for
    kg*m^2, "ms" for s, ...); where it prints SI, the value comes back unchanged.
    """
    target = handout_unit or _HANDOUT_UNIT.get(unit.replace("·", "*"), "")
    if not target or target == unit:
        return value, unit
    factor = 1.0 / _unit_factor(target)

    def scale(v):
        if isinstance(v, list):
            return [scale(x) for x in v]
        if isinstance(v, dict):
            return {"re": scale(v["re"]), "im": scale(v["im"])}
        if isinstance(v, str):  # "inf"
            return v
        return float(f"{v * factor:.12g}")  # no 0.33299999999999996 for 1/3

    return scale(value), target


def record(key: str, value, *, unit: str, note: str = "", exercise: str | None = None,
           show: bool = True, rtol: float = DEFAULT_RTOL, atol: float = 0.0,
           factor: float = 1.0, points: float = 1.0, given: bool = False,
           alternatives: dict[str, Any] | None = None, handout_unit: str = "") -> None:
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
    rtol, atol : float
        Tolerance of the grader: ``|got - value| <= atol + rtol * |value|``. Give ``atol`` for
        a value that may be zero (an overshoot, a pole at the origin).
    factor : float
        A tolerance by ratio, >= 1: a real value of the same sign within ``value / factor`` and
        ``value * factor`` passes too. For a gain found on a geometric grid, the grid's step
        ratio accepts one step either way (a linear ``rtol`` cannot: one step up is a larger
        difference than one step down).
    points : float
        What the key is worth in a report (0: recorded for information only).
    given : bool
        The value is stated in the handout or is a parameter of the exercise (a target such as
        a 15 rad/s bandwidth): the student edition may show it.
    alternatives : dict, optional
        ``{reading: value}``: other readings of the handout that the grader accepts in full,
        each named by what it reads differently (``"Jg at the gearhead output, reflected"``).
    handout_unit : str
        The unit to show beside SI, when not the handout's usual one for ``unit``.

    See Also
    --------
    handson_lab.grading.compare : how a submitted value is compared with the key.

    Recording the same key again replaces the earlier value (re-running a cell is normal).
    """
    if not isinstance(key, str) or not _KEY.match(key):
        raise ValueError(f"answer key {key!r} must look like 'm1.name' or 'm1.group.name'")
    if not isinstance(unit, str) or not unit:
        raise ValueError(f"answer {key!r}: unit must be a non-empty string ('-' if none)")
    for name, tol in (("rtol", rtol), ("atol", atol), ("points", points)):
        if not isinstance(tol, numbers.Real) or not tol >= 0:
            raise ValueError(f"answer {key!r}: {name} must be a number >= 0, not {tol!r}")
    if not isinstance(factor, numbers.Real) or not 1 <= factor < math.inf:
        raise ValueError(f"answer {key!r}: factor must be a number >= 1, not {factor!r}")
    try:
        encoded = _encode(value)
        alts = tuple({"reading": str(reading), "value": _encode(v)}
                     for reading, v in (alternatives or {}).items())
        handout_value(encoded, unit, handout_unit)  # an unknown handout unit fails here
    except ValueError as exc:
        raise ValueError(f"answer {key!r}: {exc}") from None
    ans = Answer(key, encoded, unit, note, exercise or _exercise_from_key(key),
                 rtol=float(rtol), atol=float(atol), factor=float(factor), points=float(points),
                 given=bool(given),
                 alternatives=alts, handout_unit=handout_unit)
    _RECORDS[key] = ans
    path = os.environ.get(ANSWERS_ENV)
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(asdict(ans)) + "\n")
    if show:
        _show(ans)


def record_tf(key: str, system, *, unit: str, poles: bool | str = False, note: str = "",
              alternatives: dict[str, Any] | None = None, **kwargs) -> None:
    """Record a SISO transfer function in one call: ``key.num``, ``key.den`` and ``key.poles``.

    The coefficients (highest power first) are the system's, made monic (a transfer function
    from :func:`handson_lab.symbolic.to_tf` already is); ``unit`` is the transfer function's
    (``"rad/V"``), the numerator's coefficients carry it. With ``poles`` (True, or the poles'
    note), the poles are recorded too (rad/s), highest real part first: real numbers when
    they are all real. ``note`` goes to the numerator; ``kwargs`` (``exercise``, tolerances)
    to every :func:`record`. ``alternatives`` maps a reading of the handout to the transfer
    function it gives: each part (numerator, denominator, poles) that the reading changes gets
    that reading as an accepted alternative. The notebook shows one line, the transfer
    function factored (:func:`handson_lab.style.factored_latex`), not the coefficient arrays.

    In the student edition the instructor-only arguments go as in :func:`record`, and a note
    given as ``poles`` becomes ``poles=True``.
    """
    num, den, pol = _tf_parts(system, poles)
    others = {reading: _tf_parts(other, poles) for reading, other in (alternatives or {}).items()}
    show = kwargs.pop("show", True)

    def changed(part, value):
        return {reading: parts[part] for reading, parts in others.items()
                if not _same(parts[part], value)} or None

    record(f"{key}.num", num, unit=f"{unit} (coefficients, s^k)",
           note=f"{note}; denominator monic" if note else "denominator monic",
           alternatives=changed(0, num), show=False, **kwargs)
    record(f"{key}.den", den, unit="- (coefficients, s^k)", note="monic; highest power first",
           alternatives=changed(1, den), show=False, **kwargs)
    if poles:
        record(f"{key}.poles", pol, unit="rad/s",
               note=poles if isinstance(poles, str) else "highest real part first",
               alternatives=changed(2, pol), show=False, **kwargs)
    if show:
        _show_tf(key, system, unit, note, bool(poles), len(others))


def _tf_parts(system, poles) -> tuple:
    """Monic numerator and denominator, and (if ``poles``) the poles as :func:`record_tf`
    records them."""
    from .analysis import poles as system_poles, tf_coefficients   # python-control: not at import

    num, den = tf_coefficients(system)
    num, den = num / den[0], den / den[0]
    values = None
    if poles:
        p = system_poles(system)
        values = (sorted(p.real, reverse=True) if np.all(p.imag == 0)
                  else sorted(p, key=lambda z: (-z.real, -z.imag)))
    return num, den, values


def _same(a, b) -> bool:
    """Whether two recorded values are equal but for round-off (a reading that changes nothing)."""
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-9, atol=0.0))


def _with_handout(value, unit: str, handout_unit: str = "") -> str:
    hv, hu = handout_value(value, unit, handout_unit)
    text = f"{_fmt(value)} {unit}"
    return text if hu == unit else f"{text} ({_fmt(hv)} {hu})"


def _show(ans: Answer) -> None:
    text = f"{ans.key} = {_with_handout(ans.value, ans.unit, ans.handout_unit)}" + (
        f"   ({ans.note})" if ans.note else "")
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display
    except ImportError:  # plain Python without IPython
        print(text)
        return
    if get_ipython() is None:
        print(text)
        return
    hv, hu = handout_value(ans.value, ans.unit, ans.handout_unit)
    beside = "" if hu == ans.unit else f" ({_fmt(hv)} {_md_text(hu)})"
    note = f" — {_md_text(ans.note)}" if ans.note else ""
    # the other readings' values stay in the key: a page of arrays helps no student here
    n = len(ans.alternatives)
    alts = f" ({n} other reading{'s' if n > 1 else ''} accepted)" if n else ""
    # the metadata marks the output as the record's, which a report leaves out
    display(Markdown(f"**`{ans.key}`** = `{_fmt(ans.value)}` {_md_text(ans.unit)}{beside}{note}"
                     f"{alts}"), metadata={"handson_lab": {"record": ans.key}})


def _show_tf(key: str, system, unit: str, note: str, poles: bool, n_alternatives: int) -> None:
    """One line for a transfer function :func:`record_tf` recorded: factored, not its arrays."""
    from .style import factored_latex            # python-control: not at import

    parts = "numerator, denominator" + (" and poles" if poles else "")
    alts = (f"; {n_alternatives} other reading{'s' if n_alternatives > 1 else ''} accepted"
            if n_alternatives else "")
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display
    except ImportError:
        get_ipython = None
    if get_ipython is None or get_ipython() is None:
        print(f"{key}: {parts} recorded ({unit}){alts}" + (f"   ({note})" if note else ""))
        return
    note = f" — {_md_text(note)}" if note else ""
    display(Markdown(f"**`{key}`** = ${factored_latex(system)}$ {_md_text(unit)}{note} "
                     f"({parts} recorded{alts})"), metadata={"handson_lab": {"record": key}})


_MARKDOWN_SPECIAL = re.compile(r"([\\`*_{}\[\]<>#|$~])")


def _md_text(text: str) -> str:
    """``text`` as literal Markdown: ``N*m/rad`` and ``kfc*Lh`` without italics, ``$`` no math."""
    return _MARKDOWN_SPECIAL.sub(r"\\\1", str(text))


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


_EXERCISE = re.compile(r"^\s*(pre-?lab|lab)\s*(\d+)", re.I)


def exercise_rank(module: str, exercise: str) -> tuple:
    """Sort key of an exercise in the handout: module, pre-lab before lab, then the number."""
    m = _EXERCISE.match(exercise)
    part, number = ((0 if m.group(1).lower().startswith("pre") else 1), int(m.group(2))) \
        if m else (2, 0)
    return (module, part, number)


def handout_order(answers: Iterable[Answer]) -> list[Answer]:
    """``answers`` in the order of the handout's exercises; recording order within one."""
    return sorted(answers, key=lambda a: exercise_rank(a.module, a.exercise))


def _tolerance(a: Answer) -> str:
    parts = [f"{a.rtol * 100:.3g} %"]
    if a.atol:
        parts.append(f"± {a.atol:.3g} {a.unit}")
    text = " + ".join(parts)
    return text + (f", or within a factor {a.factor:.3g}" if a.factor > 1 else "")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _markdown(answers: list[Answer], by_hand: list[ByHand]) -> str:
    out = ["# HandsOn-SEA answer key", "",
           "In the order of the handout's exercises. Values in SI units, with the handout's "
           "units beside them (\"= SI\" where the handout prints SI). A value passes if "
           "|got − value| ≤ atol + rtol·|value| (its tolerance; with a factor f, also if "
           "value/f ≤ got ≤ value·f), or if it matches an accepted reading. *Given* values are stated in the handout or set as parameters.", ""]
    modules = sorted({a.module for a in answers} | {b.module for b in by_hand})
    for module in modules:
        out += [f"## Module {module[1:]}", "",
                "| key | exercise | value (SI) | unit | handout units | tolerance | points | "
                "accepted readings | note |", "|---|---|---|---|---|---|---|---|---|"]
        for a in (a for a in answers if a.module == module):
            hv, hu = handout_value(a.value, a.unit, a.handout_unit)
            beside = "= SI" if hu == a.unit else f"{_fmt(hv)} {hu}"
            alts = "; ".join(f"{x['reading']}: {_fmt(x['value'])}" for x in a.alternatives)
            points = f"{a.points:g}" + (" (given)" if a.given else "")
            cells = [f"`{a.key}`", a.exercise, _fmt(a.value), a.unit, beside, _tolerance(a),
                     points, alts or "—", a.note]
            out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        hand = [b for b in by_hand if b.module == module]
        if hand:
            out += ["", "Graded by hand (prose answers):", "",
                    "| grade id | exercise | points |", "|---|---|---|"]
            out += [f"| `{b.grade_id}` | {b.exercise} | {b.points:g} |" for b in hand]
        out.append("")
    return "\n".join(out)


def write_key(answers: Iterable[Answer], out_dir: str | os.PathLike,
              by_hand: Iterable[ByHand] = ()) -> dict[str, Path]:
    """Write the answer key as JSON, Markdown and CSV into ``out_dir``; return the paths.

    Answers come out in handout order (:func:`handout_order`), each with its value in the
    handout's units beside SI.
    """
    answers = handout_order(answers)
    by_hand = sorted(by_hand, key=lambda b: exercise_rank(b.module, b.exercise))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "answer-key.json", "md": out / "answer-key.md",
             "csv": out / "answer-key.csv"}
    rows = []
    for a in answers:
        d = asdict(a)
        d["handout_value"], d["handout_unit"] = handout_value(a.value, a.unit, a.handout_unit)
        d["alternatives"] = list(a.alternatives)
        rows.append(d)
    doc = {"format": KEY_FORMAT, "answers": rows, "by_hand": [asdict(b) for b in by_hand]}
    paths["json"].write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    paths["md"].write_text(_markdown(answers, by_hand), encoding="utf-8")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["key", "exercise", "value", "unit", "handout_value", "handout_unit", "rtol",
                "atol", "factor", "points", "given", "alternatives", "note"])
    for a, d in zip(answers, rows):
        w.writerow([a.key, a.exercise, json.dumps(a.value), a.unit,
                    json.dumps(d["handout_value"]), d["handout_unit"], a.rtol, a.atol,
                    f"{a.factor:g}", f"{a.points:g}", "yes" if a.given else "",
                    json.dumps({x["reading"]: x["value"] for x in a.alternatives})
                    if a.alternatives else "", a.note])
    paths["csv"].write_text(buf.getvalue(), encoding="utf-8")
    return paths


def read_key(path: str | os.PathLike) -> tuple[list[Answer], list[ByHand]]:
    """Read ``answer-key.json`` (this format or the older plain list) as answers and prose items.

    Values stay JSON-ready (``"inf"``, ``{"re", "im"}``); :func:`load_key` decodes them.
    """
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    if isinstance(data, list):  # the first format: a list of answers, no grading fields
        return [Answer.from_dict(d) for d in data], []
    if not isinstance(data, dict) or "answers" not in data:
        raise ValueError(f"{path}: not an answer key (no 'answers')")
    by_hand = [ByHand(**{k: d[k] for k in ("module", "grade_id", "exercise", "points")})
               for d in data.get("by_hand", [])]
    return [Answer.from_dict(d) for d in data["answers"]], by_hand


def load_key(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``answer-key.json`` back as ``{key: value}`` with complex and inf restored."""
    return {a.key: _decode(a.value) for a in read_key(path)[0]}
