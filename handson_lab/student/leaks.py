"""Finding the values of an answer key in a notebook: the check of a student edition.

See Also
--------
handson_lab.student : the student edition, and what counts as a leak.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Iterable

__all__ = ["MIN_FIGURES", "Leak", "number_renderings", "find_leaks"]


_SUPER = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺", "0123456789-+")
_NUMBER = re.compile(
    r"(?<![\w.])(?P<mant>\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+\.\d*|\.\d+|\d+)"
    r"(?:\s*[eE]\s*(?P<e1>[-+−]?\d+)"
    r"|\s*(?:[·×*]|\\cdot|\\times)\s*10\s*(?:\^|\*\*)\s*\{?\s*(?P<e2>[-+−]?\d+)\s*\}?"
    r"|\s*(?:[·×*]|\\cdot|\\times)\s*10(?P<e3>[⁻⁺]?[⁰¹²³⁴⁵⁶⁷⁸⁹]+))?")
#: Numbers with fewer significant figures than this are not searched for: "2 %", "0.5" and
#: "5 s" are everywhere. Two figures is how a careless prose line rounds a result ("98 V/rad",
#: "4.6e-3"), so two are searched for too.
MIN_FIGURES = 2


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
    for shown, value, figures, _ in _renderings_in(text):
        yield shown, value, figures


#: A key's unit that names (input, result) pairs: ``"[Hz, N*m*s/rad] pairs"``, ``"N, Hz"``.
_PAIRS = re.compile(r"^\[?[^,\[\]]+,\s*[^,\[\]]+\]?(\s+pairs)?$")


def _results(value, unit: str):
    """``value`` without the inputs of its pairs when ``unit`` names pairs: the frequencies
    and amplitudes a measurement was made at are the protocol's, not the answer."""
    if not (isinstance(value, list) and _PAIRS.match(unit or "")):
        return value
    if all(isinstance(x, list) and len(x) == 2 for x in value):
        return [x[1] for x in value]  # [[f, |Z|], ...]
    return value[1::2] if len(value) % 2 == 0 else value  # [A1, f1, A2, f2, ...]


def _key_numbers(answer, alternatives: bool = True) -> list[float]:
    from ..answers import handout_value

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
    if alternatives:
        values += [a["value"] for a in answer.alternatives]
    found = set(x for v in values for x in flat(_results(v, answer.unit)))
    if not alternatives:  # the two-figure search: a monic polynomial's leading 1 tells nothing
        found = {x for x in found if not (x == int(x) and x < 10)}
    return sorted(found)


def _renderings_in(text: str):
    """:func:`number_renderings`, each with the text that follows it."""
    for m in _NUMBER.finditer(text):
        mant = m.group("mant")
        exp = m.group("e1") or m.group("e2") or (m.group("e3") or "").translate(_SUPER) or "0"
        try:
            value = float(mant.replace(",", "")) * 10.0 ** int(exp.replace("−", "-"))
        except (ValueError, OverflowError):
            continue
        yield m.group(0), value, _figures(mant), text[m.end():m.end() + 24]


_WORD = re.compile(r"^[\s\u00a0\u202f]*([A-Za-zµΩ°][\w·/*^µΩ°-]*)")


def _counts_something_else(shown: str, after: str, key_units: set) -> bool:
    """A whole number written before a word that is not the key's unit ("24 trials", "±24 V"
    beside a key of 24.5 %): at two figures, a count or a given of the protocol, not the key's
    value rounded. Only for a key with a unit: a dimensionless key ("-") is written beside any
    word (a polynomial's coefficient 366.9 as "370 rad/s")."""
    def bare(u: str) -> str:
        return re.sub(r"[\s*·⋅]", "", u)

    real = {bare(u) for u in key_units} - {"", "-", "1"}
    word = _WORD.match(after)
    if not (shown.isdigit() and real and word):
        return False
    w = bare(word.group(1))
    return w not in real and not ("%" in real and w.startswith("per"))


def find_leaks(nb, answers: Iterable, *, min_figures: int = MIN_FIGURES) -> list[Leak]:
    """The values of the *to find* keys in ``answers`` that ``nb`` shows anywhere.

    Every number written with at least ``min_figures`` significant figures in a cell's
    source, outputs, attachments or metadata, or in the notebook's metadata, is compared with
    each key value (SI, the handout's units, accepted readings; sign ignored) rounded to the
    same number of figures (the accepted readings from three figures on). Keys recorded
    ``given=True`` are skipped.
    """
    answers = [a for a in answers if not a.given]
    # an accepted reading is searched for at three figures: at two, the handout's own values
    # (Table 1's J_a = 1.3 g*cm^2 beside a reading of J at 1.30) would match by coincidence;
    # and at two figures a small whole number (a monic denominator's 1) is no value to find
    targets = {False: [(a.key, x) for a in answers for x in _key_numbers(a, alternatives=False)],
               True: [(a.key, x) for a in answers for x in _key_numbers(a)]}
    units = {a.key: {u for u in (a.unit, a.handout_unit) if u} for a in answers}
    places = [("notebook metadata", json.dumps(nb.get("metadata", {}), ensure_ascii=False))]
    for i, cell in enumerate(nb["cells"]):
        places.append((f"cell {i} source", cell["source"]))
        rest = {k: cell.get(k) for k in ("outputs", "attachments", "metadata") if cell.get(k)}
        if rest:
            places.append((f"cell {i} outputs/metadata", json.dumps(rest, ensure_ascii=False)))
    leaks = []
    for where, text in places:
        for shown, value, figures, after in _renderings_in(text):
            if figures < min_figures or figures > 15:
                continue
            for key, x in targets[figures >= 3]:
                if abs(float(f"{x:.{figures - 1}e}") - value) <= 1e-9 * value and not (
                        figures < 3 and _counts_something_else(shown, after, units[key])):
                    leaks.append(Leak(key, shown, where))
    return leaks
