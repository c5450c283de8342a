"""How the course's figures write numbers and draw reference lines, shared by plots and views.

Numbers as a student reads them: :func:`format_quantity` (three significant figures and the
unit, plain decimals where they are readable, never ``1e-05``) and :func:`format_time` (a
duration in the unit that fits). Reference lines: dashed for a level (:data:`LEVEL`: a final
value, the -3 dB level, a supply limit), dotted for an instant or a frequency (:data:`INSTANT`:
a settling time, a bandwidth) and for a band; "unstable" in :data:`UNSTABLE_STYLE`.

>>> format_quantity(0.0049), format_quantity(1e-5), format_quantity(12345)
('0.00490', '1.00×10⁻⁵', '12300')
>>> format_time(0.00344) == "3.44\N{NO-BREAK SPACE}ms"
True
"""

from __future__ import annotations

import math
import re

from .measure.sweep import HALF_POWER_DB

__all__ = ["format_quantity", "format_time", "format_frequency", "format_pole", "factored_latex",
           "db_text", "half_power_label", "math_symbol", "split_unit", "db_label", "gain_unit_text",
           "DEFAULT_GAIN_LABEL", "LEVEL", "INSTANT", "REF_COLOR", "MINUS", "UNSTABLE_STYLE"]

#: Text drawn where a system or a run is unstable, instead of a diverging curve.
UNSTABLE_STYLE = dict(color="tab:red", fontsize=16, fontweight="bold", ha="center",
                      va="center")
#: Style of the reference lines: dashed for a level (final value, −3 dB, supply limit),
#: dotted for an instant or a frequency (settling time, bandwidth) and for a band.
LEVEL, INSTANT = "--", ":"
#: Legend proxies for reference lines drawn in each curve's own colour.
REF_COLOR = "0.35"
MINUS = "\N{MINUS SIGN}"

_SUPERSCRIPT = str.maketrans("-0123456789", "\N{SUPERSCRIPT MINUS}⁰¹²³⁴⁵⁶⁷⁸⁹")


def _significant(x: float, sig: int) -> str:
    """``x`` in plain decimal notation rounded to ``sig`` significant figures (no exponent):
    0.490, 2.51, 1230."""
    if x == 0:
        return "0"
    exponent = math.floor(math.log10(abs(x)))
    decimals = sig - 1 - exponent
    x = round(x, decimals)
    if x != 0 and math.floor(math.log10(abs(x))) != exponent:  # 9.996 -> 10.0: one digit more
        decimals -= 1
    text = f"{x:.{max(decimals, 0)}f}"
    return text.replace("-", MINUS)


def format_quantity(value: float, unit: str = "", sig: int = 3) -> str:
    """A number with ``sig`` significant figures and its unit, readable at any size.

    Plain decimals from 0.001 to 99 999 (``0.490 V/rad``, ``3000 V/rad``); outside that range a
    power of ten (``1.00×10⁻⁵ V·s/rad``), never Python's ``1e-05``.

    Parameters
    ----------
    value : float
        The number, in ``unit``.
    unit : str
        Written after the number (a no-break space between); empty for none.
    sig : int
        Significant figures (at least 1).

    See Also
    --------
    format_time : a duration in µs, ms or s.
    """
    if sig < 1:
        raise ValueError(f"sig must be at least 1, got {sig!r}")
    value = float(value)
    tail = f"\N{NO-BREAK SPACE}{unit}" if unit else ""
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return ("\N{INFINITY}" if value > 0 else MINUS + "\N{INFINITY}") + tail
    if value == 0:
        return "0" + tail
    # Round first, then choose the notation: 0.00099996 is "0.00100", not "1.00×10⁻³".
    value = round(value, sig - 1 - math.floor(math.log10(abs(value))))
    exponent = math.floor(math.log10(abs(value)))
    if -3 <= exponent < 5:
        return _significant(value, sig) + tail
    mantissa = f"{value / 10.0**exponent:.{sig - 1}f}".replace("-", MINUS)
    return (mantissa + "\N{MULTIPLICATION SIGN}10" + str(exponent).translate(_SUPERSCRIPT)
            + tail)


def format_time(seconds: float, sig: int = 3) -> str:
    """A duration in the unit that fits: ns, µs, ms or s, with ``sig`` significant figures.

    ``format_time(3.44) == "3.44 s"``, ``format_time(0.00344) == "3.44 ms"``,
    ``format_time(2.5e-5) == "25.0 µs"``; ``inf`` (a response that does not settle within the
    record) reads "beyond the record", NaN reads "n/a".

    Parameters
    ----------
    seconds : float
        The duration in s.
    sig : int
        Significant figures.

    See Also
    --------
    format_quantity : any number with its unit.
    """
    t = float(seconds)
    if math.isnan(t):
        return "n/a"
    if math.isinf(t):
        return "beyond the record" if t > 0 else f"{MINUS}\N{INFINITY} s"
    if t == 0:
        return "0\N{NO-BREAK SPACE}s"
    for scale, unit in ((1.0, "s"), (1e-3, "ms"), (1e-6, "µs"), (1e-9, "ns")):
        # Round first: 0.9996 s is "1.00 s", not "1000 ms".
        if abs(float(_significant(t / scale, sig).replace(MINUS, "-"))) >= 1 or unit == "ns":
            return f"{_significant(t / scale, sig)}\N{NO-BREAK SPACE}{unit}"
    raise AssertionError("unreachable")


def format_frequency(w: float) -> str:
    """An angular frequency in rad/s with Hz beside it: ``62.8 rad/s (10 Hz)``."""
    return f"{w:.3g} rad/s ({w / (2 * math.pi):.3g} Hz)"


def format_pole(p) -> str:
    """A pole in rad/s: ``12.5 rad/s`` on the real axis, ``−3 ± 40j rad/s`` off it."""
    p = complex(p)
    re_text = format_quantity(p.real)
    if abs(p.imag) <= 1e-9 * max(1.0, abs(p)):
        return f"{re_text} rad/s"
    return f"{re_text} ± {format_quantity(abs(p.imag))}j rad/s"


def _latex_number(x: float, sig: int) -> str:
    """``x`` as :func:`format_quantity` writes it, in LaTeX (``3.20\\times10^{7}``)."""
    text = format_quantity(x, sig=sig).replace(MINUS, "-")
    mantissa, times, power = text.partition("\N{MULTIPLICATION SIGN}10")
    if not times:
        return mantissa
    digits = power.translate(str.maketrans("\N{SUPERSCRIPT MINUS}⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789"))
    return f"{mantissa}\\times10^{{{digits}}}"


def factored_latex(system, *, var: str = "s", sig: int = 3) -> str:
    """A SISO transfer function in LaTeX, factored as its Bode plot reads it.

    ``K s^n`` times ``(1 + s/z)`` over ``(1 + s/p)`` for each real zero and pole (``1 - s/z``
    on the right half-plane), ``(1 + 2 zeta s/w + s^2/w^2)`` for each complex pair, with
    ``sig`` significant figures: ``K`` is the low-frequency gain (the DC gain when ``n`` is
    0) and each corner a frequency in rad/s, which an expanded polynomial hides. A zero and a
    pole that read alike at ``sig`` figures cancel.

    Parameters
    ----------
    system : python-control LTI
        SISO, continuous.
    var : str
        The Laplace variable's symbol.
    sig : int
        Significant figures.

    Returns
    -------
    str
        LaTeX without the surrounding ``$``.

    See Also
    --------
    handson_lab.symbolic.tf_latex : the expanded polynomials, as python-control prints them.

    >>> import control
    >>> print(factored_latex(control.tf([20.0], [1.0, 12.0, 20.0, 0.0])))
    \\frac{1.00}{s\\,\\left(1 + \\frac{s}{2.00}\\right)\\left(1 + \\frac{s}{10.0}\\right)}
    """
    import numpy as np

    from .analysis import tf_coefficients

    num, den = tf_coefficients(system)

    def factors(coeffs):
        """(power of s at the origin, lowest non-zero coefficient, factor texts)."""
        c = np.trim_zeros(np.asarray(coeffs, dtype=float), "b")
        at_zero = np.asarray(coeffs).size - c.size            # roots at s = 0
        texts = []
        roots = np.roots(c) if c.size > 1 else np.array([])
        for r in sorted(roots, key=abs):
            if r.imag < -1e-12 * abs(r):
                continue
            w = abs(r)
            if abs(r.imag) <= 1e-12 * w:
                sign = "+" if r.real < 0 else "-"
                texts.append(f"\\left(1 {sign} \\frac{{{var}}}{{{_latex_number(w, sig)}}}\\right)")
            else:
                zeta = -r.real / w
                two_zeta = _latex_number(2 * zeta, sig)
                texts.append(f"\\left(1 + {two_zeta}\\frac{{{var}}}{{{_latex_number(w, sig)}}}"
                             f" + \\frac{{{var}^2}}{{{_latex_number(w, sig)}^2}}\\right)")
        return at_zero, float(c[-1]), texts

    n_num, low_num, top = factors(num)
    n_den, low_den, bottom = factors(den)
    for text in list(top):                  # a pole and a zero alike at the figures shown
        if text in bottom:
            top.remove(text)
            bottom.remove(text)
    top, bottom = "".join(top), "".join(bottom)
    gain = _latex_number(low_num / low_den, sig)
    power = n_num - n_den
    origin = "" if power == 0 else (var if abs(power) == 1 else f"{var}^{{{abs(power)}}}")
    if power > 0:
        top = origin + (f"\\,{top}" if top else "")
    elif power < 0:
        bottom = origin + (f"\\,{bottom}" if bottom else "")
    if not bottom:
        return f"{gain}\\,{top}" if top else gain
    return f"\\frac{{{gain}\\,{top}}}{{{bottom}}}" if top else f"\\frac{{{gain}}}{{{bottom}}}"


def db_text(level_db: float) -> str:
    """A level in dB with its sign, to two decimals: ``−3.01``."""
    return f"{level_db:+.2f}".replace("-", MINUS)


def half_power_label(level_db: float) -> str:
    """The legend text of a level below the DC gain: "half-power level" for −3.01 dB."""
    if abs(level_db - HALF_POWER_DB) < 1e-9:
        return f"half-power level (DC gain {db_text(level_db)} dB)"
    return f"DC gain {db_text(level_db)} dB"


def math_symbol(label: str) -> str:
    """``K_p`` -> ``$K_p$`` (typeset with its subscript); anything else unchanged."""
    return f"${label}$" if re.fullmatch(r"[A-Za-z]+_\{?[A-Za-z0-9]+\}?", label) else label


def split_unit(label: str) -> tuple[str, str]:
    """``"gain |ω/V| ((rad/s)/V)"`` -> ``("gain |ω/V|", "(rad/s)/V")``: a trailing
    parenthesised unit (parentheses may nest), or ``(label, "")``."""
    label = label.rstrip()
    if not label.endswith(")"):
        return label, ""
    depth = 0
    for i in range(len(label) - 1, -1, -1):
        depth += {")": 1, "(": -1}.get(label[i], 0)
        if depth == 0:
            return label[:i].rstrip(), label[i + 1:-1]
    return label, ""


DEFAULT_GAIN_LABEL = "gain |G| (output/input)"


def db_label(gain_label: str) -> str:
    """The axis label of a gain in dB: the gain's unit becomes the dB reference."""
    name, unit = split_unit(gain_label)
    if gain_label == DEFAULT_GAIN_LABEL or not unit:
        return f"{name} (dB)"
    return f"{name} (dB re 1 {unit})"


def gain_unit_text(gain_unit: str | None) -> str:
    """A gain's unit as a label's tail: " V/rad", " (dimensionless)" or " (unit not given)"."""
    if gain_unit is None or not gain_unit.strip():
        return " (unit not given)"
    if gain_unit.strip() in ("1", "dimensionless", "-"):
        return " (dimensionless)"
    return f" {gain_unit.strip()}"
