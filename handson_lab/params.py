"""Parameters of HandsOn-SEA, in SI units, each traced to where it came from.

The handout's tables (``lab-modules.txt``, Table 1 and Table 2) are typed here once, in the
handout's own units; the conversion to SI happens in this module and nowhere else. A
:class:`ParameterSet` is immutable: a variant (a stiffer flexure, another motor) is a new set made
with :meth:`ParameterSet.replace`.

>>> from handson_lab.params import TABLE1
>>> TABLE1.Ja                      # SI float, kg*m^2
1.3e-07
>>> TABLE1["Ja"].handout_value, TABLE1["Ja"].handout_unit
(1.3, 'gr-cm^2')
>>> stiff = TABLE1.replace(kf=10.0)   # N*m/rad
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field, replace as _dc_replace
from typing import Iterator, Mapping

__all__ = [
    "UNITS",
    "Parameter",
    "ParameterSet",
    "TABLE1",
    "TABLE2",
    "to_si",
]

#: Handout (or data-sheet) unit -> (factor to SI, SI unit). The only place units are converted.
UNITS: dict[str, tuple[float, str]] = {
    "gr-cm^2": (1e-7, "kg*m^2"),  # 1 g*cm^2 = 1e-3 kg * 1e-4 m^2
    "kg*m^2": (1.0, "kg*m^2"),
    "N-mm/rad": (1e-3, "N*m/rad"),
    "N*m/rad": (1.0, "N*m/rad"),
    "N-mm-s/rad": (1e-3, "N*m*s/rad"),
    "N*m*s/rad": (1.0, "N*m*s/rad"),
    "mN-m/A": (1e-3, "N*m/A"),
    "N*m/A": (1.0, "N*m/A"),
    "rad/sec/V": (1.0, "rad/(V*s)"),
    "V*s/rad": (1.0, "V*s/rad"),
    "mH": (1e-3, "H"),
    "H": (1.0, "H"),
    "Ohm": (1.0, "Ohm"),
    "ms": (1e-3, "s"),
    "s": (1.0, "s"),
    "mm": (1e-3, "m"),
    "m": (1.0, "m"),
    "N/mm^2": (1e6, "Pa"),
    "Pa": (1.0, "Pa"),
    "deg": (math.pi / 180.0, "rad"),
    "rad": (1.0, "rad"),
    "V": (1.0, "V"),
    "A": (1.0, "A"),
    "N": (1.0, "N"),
    "Hz": (1.0, "Hz"),
    "counts/rev": (1.0, "counts/rev"),
    "-": (1.0, "-"),
}


def to_si(value: float, unit: str) -> tuple[float, str]:
    """Convert ``value`` in ``unit`` (a key of :data:`UNITS`) to ``(si_value, si_unit)``."""
    try:
        factor, si_unit = UNITS[unit]
    except KeyError:
        raise ValueError(f"unknown unit {unit!r}; known units: {', '.join(UNITS)}") from None
    return value * factor, si_unit


@dataclass(frozen=True)
class Parameter:
    """One physical parameter.

    Attributes
    ----------
    symbol : str
        Short name, also the attribute name in a :class:`ParameterSet` (``"Ja"``).
    description : str
        What it is, in words.
    value : float
        Value in SI units (``unit``).
    unit : str
        SI unit of ``value``.
    handout_value, handout_unit :
        The number and unit as the source prints them (``None`` for derived variants).
    source : str
        Where the number comes from.
    reading : str
        How an ambiguous source line was read (empty when nothing needed a reading).
    positive : bool
        Whether only values > 0 make physical sense (checked on construction).
    """

    symbol: str
    description: str
    value: float
    unit: str
    handout_value: float | None = None
    handout_unit: str | None = None
    source: str = ""
    reading: str = ""
    positive: bool = True

    def __post_init__(self):
        try:
            v = float(self.value)
        except (TypeError, ValueError):
            raise ValueError(
                f"parameter {self.symbol!r}: value {self.value!r} is not a number") from None
        if math.isnan(v) or math.isinf(v):
            raise ValueError(f"parameter {self.symbol!r}: value must be finite, got {v}")
        if self.positive and v <= 0:
            raise ValueError(
                f"parameter {self.symbol!r} ({self.description}) must be > 0, got {v} {self.unit}")
        object.__setattr__(self, "value", v)

    @classmethod
    def from_handout(cls, symbol, description, handout_value, handout_unit, source, reading="",
                     positive=True):
        """Make a parameter from a number in a source's unit, converting it to SI."""
        si, si_unit = to_si(handout_value, handout_unit)
        return cls(symbol, description, si, si_unit, handout_value, handout_unit, source, reading,
                   positive)


@dataclass(frozen=True)
class ParameterSet(Mapping):
    """An immutable, named set of :class:`Parameter`.

    ``pset.X`` is the SI float of parameter ``X``; ``pset["X"]`` is the whole
    :class:`Parameter`. Iterating yields the symbols in table order.
    """

    name: str
    parameters: tuple[Parameter, ...]
    _index: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        index = {}
        for p in self.parameters:
            if p.symbol in index:
                raise ValueError(f"parameter set {self.name!r}: {p.symbol!r} appears twice")
            index[p.symbol] = p
        object.__setattr__(self, "_index", index)

    # Mapping interface -------------------------------------------------------------------------
    def __getitem__(self, symbol: str) -> Parameter:
        try:
            return self._index[symbol]
        except KeyError:
            raise KeyError(
                f"{symbol!r} is not a parameter of {self.name!r}; it has {', '.join(self._index)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __getattr__(self, symbol: str) -> float:
        if symbol.startswith("_"):
            raise AttributeError(symbol)
        try:
            return self._index[symbol].value
        except KeyError:
            raise AttributeError(
                f"{symbol!r} is not a parameter of {self.name!r}; it has {', '.join(self._index)}"
            ) from None

    def __dir__(self):
        return [*super().__dir__(), *self._index]

    # Values ------------------------------------------------------------------------------------
    def as_dict(self) -> dict[str, float]:
        """Symbol -> SI value, as a plain dict (handy for SymPy ``subs``)."""
        return {k: p.value for k, p in self._index.items()}

    def replace(self, name: str | None = None, **changes: float) -> "ParameterSet":
        """A new set with some values changed (given in SI units); the rest is shared.

        >>> from handson_lab.params import TABLE1
        >>> TABLE1.replace(kf=10.0).kf
        10.0
        """
        unknown = [k for k in changes if k not in self._index]
        if unknown:
            raise ValueError(
                f"{', '.join(map(repr, unknown))} not in parameter set {self.name!r}; "
                f"it has {', '.join(self._index)}")
        new = []
        for p in self.parameters:
            if p.symbol in changes:
                new.append(_dc_replace(p, value=changes[p.symbol], handout_value=None,
                                       handout_unit=None, source=f"changed from {self.name}",
                                       reading=""))
            else:
                new.append(p)
        label = name or f"{self.name} ({', '.join(f'{k}={v:g}' for k, v in changes.items())})"
        return ParameterSet(label, tuple(new))

    def extend(self, *parameters: Parameter, name: str | None = None) -> "ParameterSet":
        """A new set with further parameters appended."""
        return ParameterSet(name or self.name, self.parameters + tuple(parameters))

    # Display -----------------------------------------------------------------------------------
    def table(self) -> "ParameterTable":
        """A table view with the handout's units beside SI, for notebooks and consoles."""
        return ParameterTable(self)

    def __repr__(self):
        inner = ", ".join(f"{p.symbol}={p.value:.6g}" for p in self.parameters)
        return f"ParameterSet({self.name!r}: {inner})"


def _fmt(x: float | None) -> str:
    return "" if x is None else f"{x:.6g}"


@dataclass(frozen=True)
class ParameterTable:
    """Rows of a :class:`ParameterSet`: renders as HTML in Jupyter and as text elsewhere."""

    pset: ParameterSet
    columns = ("symbol", "description", "handout", "SI", "source / reading")

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        out = []
        for p in self.pset.parameters:
            hand = (f"{_fmt(p.handout_value)} {p.handout_unit}" if p.handout_unit else "")
            note = p.source + (f" — reading: {p.reading}" if p.reading else "")
            out.append((p.symbol, p.description, hand, f"{_fmt(p.value)} {p.unit}", note))
        return out

    def _repr_html_(self) -> str:
        head = "".join(f"<th style='text-align:left'>{c}</th>" for c in self.columns)
        body = "".join(
            "<tr>" + "".join(f"<td style='text-align:left'>{html.escape(v)}</td>" for v in r)
            + "</tr>" for r in self.rows())
        return (f"<b>{html.escape(self.pset.name)}</b><table><thead><tr>{head}</tr></thead>"
                f"<tbody>{body}</tbody></table>")

    def __str__(self) -> str:
        rows = [self.columns, *self.rows()]
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        lines = [self.pset.name]
        for r in rows:
            lines.append("  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4])
        return "\n".join(lines)

    __repr__ = __str__


_T1 = "handout Table 1"
_T2 = "handout Table 2"

#: Table 1 of the handout: motor, gearing, inertias and flexure of HandsOn-SEA.
TABLE1 = ParameterSet("HandsOn-SEA, handout Table 1", (
    Parameter.from_handout("Ja", "inertia of the motor (rotor)", 1.3, "gr-cm^2", _T1),
    Parameter.from_handout(
        "Jg", "inertia of the gearhead", 0.05, "gr-cm^2", _T1,
        reading="taken as already referred to the motor shaft, as gearhead data sheets "
                "(Maxon's among them) give it; it adds to Ja without a ratio"),
    Parameter.from_handout("Jh", "inertia of the handle about the bearing", 1.93, "gr-cm^2", _T1),
    Parameter.from_handout("Jp", "inertia of the sector pulley about the bearing", 14.7,
                           "gr-cm^2", _T1),
    Parameter.from_handout("rg", "gearhead reduction ratio", 84.0, "-", _T1 + " (84:1)",
                           reading="the nominal 84:1; the original lab files use 185193/2197 "
                                   "= 84.29 (device-facts.md)"),
    Parameter.from_handout("rc", "capstan (friction drive) reduction ratio", 73.0 / 9.0, "-",
                           _T1 + " (73:9)"),
    Parameter.from_handout("kf", "stiffness of the cross flexure pivot", 5000.0, "N-mm/rad",
                           _T1, reading="the paper lists 4000 N-mm/rad; the handout governs"),
    Parameter.from_handout("L", "motor inductance", 0.452, "mH", _T1),
    Parameter.from_handout("R", "motor resistance", 10.7, "Ohm", _T1),
    Parameter.from_handout(
        "bm", "cumulative damping of the motor", 0.025, "N-mm-s/rad", _T1,
        reading="printed 'N-mm/s'; a rotational damping is a torque per angular speed, "
                "N*mm*s/rad"),
    Parameter.from_handout("Km", "motor torque constant", 16.2, "mN-m/A", _T1),
    Parameter.from_handout(
        "Kb", "motor speed constant (printed as 'back-emf constant')", 61.7, "rad/sec/V", _T1,
        reading="61.7 rad/s per volt is a speed constant; the back-EMF constant is "
                "ke = 1/Kb = 0.0162 V*s/rad, equal to Km in SI as it must be"),
    Parameter.from_handout("tau_m", "mechanical time constant (data sheet)", 5.31, "ms", _T1,
                           reading="the data-sheet figure R*Ja/(Km*ke); compare Ja/bm"),
))

#: Table 2 of the handout: geometry and material of the compliant cross-flexure pivot (Module 3).
TABLE2 = ParameterSet("Cross-flexure pivot, handout Table 2", (
    Parameter.from_handout("t", "leaf thickness", 1.0, "mm", _T2),
    Parameter.from_handout("w", "leaf width", 4.0, "mm", _T2),
    Parameter.from_handout("l", "leaf length", 59.33, "mm", _T2),
    Parameter.from_handout("lam", "pivot ratio lambda", 0.68, "-", _T2),
    Parameter.from_handout("alpha", "half of the pivot angle 2*alpha = 90 deg", 45.0, "deg", _T2,
                           reading="the table gives 2*alpha = 90 deg, so alpha = 45 deg"),
    Parameter.from_handout("E", "Young's modulus of the leaves", 2e5, "N/mm^2", _T2),
    Parameter.from_handout(
        "Lh", "distance between the centre of rotation and the handle", 62.0, "mm", _T2,
        reading="the text extraction split this row; it reads Lh = 62 mm"),
))
