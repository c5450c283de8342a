"""The bridge from SymPy to python-control, and the symbolic helpers the derivations need.

The derivations themselves stay in the notebooks, where students see them; this module only turns
their results into numbers: a transfer function with float coefficients, a Routh array, the gain at
the stability limit, and a compact display.
"""

from __future__ import annotations

import math

import control
import sympy as sp

__all__ = [
    "substitutions",
    "evaluate",
    "solve_transfer_function",
    "num_den",
    "to_tf",
    "coefficients",
    "routh_array",
    "characteristic_polynomial",
    "routh_critical_gain",
    "collected",
    "tf_latex",
    "show",
]


def substitutions(values, expr: sp.Expr | None = None) -> dict:
    """Turn ``values`` into a SymPy substitution dict.

    ``values`` maps SymPy symbols, or symbol names, to numbers; a
    :class:`~handson_lab.params.ParameterSet` works too (its SI values, by symbol name). Names
    are matched against the free symbols of ``expr``, ignoring underscores and braces (so the
    symbol ``J_a`` takes the parameter ``Ja``); names that do not appear are ignored, so one
    parameter set serves every expression.
    """
    if values is None:
        return {}
    if hasattr(values, "as_dict"):
        values = values.as_dict()
    by_name = {}
    out = {}
    for k, v in dict(values).items():
        if isinstance(k, sp.Symbol):
            out[k] = v
        elif isinstance(k, str):
            by_name[k] = v
        else:
            raise TypeError(f"substitution key {k!r} is neither a SymPy symbol nor a name")
    if by_name:
        if expr is None:
            raise ValueError("values given by name need the expression to match them against")
        # "J_a" (a symbol named for its LaTeX subscript) matches the parameter "Ja".
        plain = {_plain(k): v for k, v in by_name.items()}
        for sym in sp.sympify(expr).free_symbols:
            if sym in out:
                continue
            if sym.name in by_name:
                out[sym] = by_name[sym.name]
            elif _plain(sym.name) in plain:
                out[sym] = plain[_plain(sym.name)]
    for sym, v in out.items():
        try:
            fv = float(v)
        except (TypeError, ValueError):
            continue  # a symbolic substitution is allowed
        if not math.isfinite(fv):
            raise ValueError(f"value of {sym} is {fv}; a transfer function needs finite values")
    return out


def _plain(name: str) -> str:
    return name.replace("_", "").replace("{", "").replace("}", "")


def evaluate(expr: sp.Expr, values) -> float | complex:
    """The number ``expr`` takes with ``values`` substituted (see :func:`substitutions`)."""
    expr = sp.sympify(expr)
    result = expr.subs(substitutions(values, expr))
    leftover = result.free_symbols
    if leftover:
        raise ValueError(f"no value given for {', '.join(sorted(map(str, leftover)))}")
    c = complex(result.evalf())
    return c.real if c.imag == 0 else c


def solve_transfer_function(equations, unknowns, output: sp.Symbol, input: sp.Symbol
                            ) -> sp.Expr:
    """Solve linear Laplace-domain equations for ``unknowns`` and return ``output / input``.

    >>> s, X, U, a = sp.symbols("s X U a")
    >>> solve_transfer_function([sp.Eq(s * X + a * X, U)], [X], X, U)
    1/(a + s)
    """
    solutions = sp.solve(list(equations), list(unknowns), dict=True)
    if len(solutions) != 1:
        raise ValueError(f"the equations have {len(solutions)} solutions for {unknowns}; "
                         "a transfer function needs exactly one")
    if output not in solutions[0]:
        raise ValueError(f"{output} is not among the unknowns {unknowns}")
    return sp.cancel(solutions[0][output] / input)


def num_den(expr: sp.Expr, s: sp.Symbol, values=None) -> tuple[sp.Poly, sp.Poly]:
    """Numerator and denominator of ``expr`` as polynomials in ``s``, after substitution.

    Common factors are cancelled symbolically before any number is substituted, so that no
    floating-point near-cancellation is left behind.
    """
    if not isinstance(s, sp.Symbol):
        raise TypeError(f"s must be a SymPy symbol, got {s!r}")
    expr = sp.sympify(expr)
    expr = sp.cancel(sp.together(expr))
    subs = substitutions(values, expr)
    if subs:
        expr = sp.cancel(sp.together(expr.subs(subs)))
    num, den = sp.fraction(expr)
    leftover = (num.free_symbols | den.free_symbols) - {s}
    if values is not None and leftover:
        names = ", ".join(sorted(map(str, leftover)))
        raise ValueError(f"no value given for {names}; pass it in values")
    if den == 0:
        raise ZeroDivisionError("the expression has a zero denominator")
    return sp.Poly(num, s), sp.Poly(den, s)


def coefficients(poly: sp.Poly | sp.Expr, s: sp.Symbol | None = None) -> list[float]:
    """Float coefficients of a polynomial, highest power first."""
    if not isinstance(poly, sp.Poly):
        poly = sp.Poly(poly, s)
    try:
        return [float(c) for c in poly.all_coeffs()]
    except TypeError:
        raise ValueError(
            f"polynomial has symbolic coefficients ({poly.free_symbols - set(poly.gens)}); "
            "substitute values first") from None


def to_tf(expr: sp.Expr, s: sp.Symbol, values=None, *, normalize: bool = True,
          name: str | None = None) -> control.TransferFunction:
    """A ``control.TransferFunction`` with float coefficients from a SymPy expression in ``s``.

    Parameters
    ----------
    expr : sympy expression
        A rational function of ``s``.
    s : sympy.Symbol
        The Laplace variable.
    values : mapping or ParameterSet, optional
        Symbol (or symbol name) -> value, SI units. Every symbol other than ``s`` must get one.
    normalize : bool
        Scale numerator and denominator so the denominator is monic. HandsOn-SEA's raw
        coefficients span twenty orders of magnitude (1e-11 s^3 next to 1e-4 s); a monic
        denominator keeps them readable and numerically tame.

    Examples
    --------
    >>> import sympy as sp
    >>> s, a = sp.symbols("s a", positive=True)
    >>> G = to_tf(1 / (s + a), s, {a: 2.0})
    >>> G.num_array[0, 0], G.den_array[0, 0]
    (array([1.]), array([1., 2.]))
    """
    num, den = num_den(expr, s, values)
    n = coefficients(num)
    d = coefficients(den)
    if normalize:
        lead = d[0]
        n = [c / lead for c in n]
        d = [c / lead for c in d]
    kwargs = {"name": name} if name else {}
    return control.tf(n, d, **kwargs)


def routh_array(poly: sp.Expr | sp.Poly, s: sp.Symbol, *, eps: sp.Symbol | None = None
                ) -> sp.Matrix:
    """The Routh array of a polynomial in ``s`` (symbolic coefficients allowed).

    A zero in the first column is replaced by a small positive ``eps`` (the textbook device); a
    whole row of zeros is replaced by the derivative of the auxiliary polynomial above it.
    Entries are simplified rational expressions.
    """
    p = poly if isinstance(poly, sp.Poly) else sp.Poly(sp.expand(poly), s)
    coeffs = p.all_coeffs()
    n = len(coeffs)
    if n < 2:
        raise ValueError("the Routh array needs a polynomial of degree 1 or more")
    cols = (n + 1) // 2
    eps = eps if eps is not None else sp.Symbol("epsilon", positive=True)
    rows = [[sp.S(c) for c in coeffs[0::2]], [sp.S(c) for c in coeffs[1::2]]]
    for r in rows:
        r.extend([sp.S(0)] * (cols - len(r)))
    for i in range(2, n):
        prev, prev2 = rows[i - 1], rows[i - 2]
        if all(sp.simplify(x) == 0 for x in prev):
            # Row of zeros: use the derivative of the auxiliary polynomial from the row above.
            order = n - i + 1
            prev = [sp.S(c) * (order - 2 * k) for k, c in enumerate(prev2)]
            prev = prev[:cols]
            rows[i - 1] = prev
        pivot = prev[0]
        if sp.simplify(pivot) == 0:
            pivot = eps
            rows[i - 1][0] = eps
        row = []
        for j in range(cols - 1):
            row.append(sp.cancel((pivot * prev2[j + 1] - prev2[0] * prev[j + 1]) / pivot))
        row.append(sp.S(0))
        rows.append(row)
    return sp.Matrix(rows)


def characteristic_polynomial(open_loop: sp.Expr, gain: sp.Symbol, values=None) -> sp.Expr:
    """The closed-loop characteristic polynomial ``D + gain*N`` of ``1 + gain*G = 0``.

    ``open_loop`` is ``G = N/D``, a SymPy expression (values substituted first, if given, then
    brought to one fraction with common factors cancelled); the result is expanded.

    >>> s, K, a = sp.symbols("s K a", positive=True)
    >>> characteristic_polynomial(1 / (s * (s + a)), K)
    K + a*s + s**2
    """
    expr = sp.sympify(open_loop)
    if values is not None:
        expr = expr.subs(substitutions(values, expr))
    num, den = sp.fraction(sp.cancel(expr))
    return sp.expand(den + gain * num)


def routh_critical_gain(char_poly: sp.Expr, gain: sp.Symbol, s: sp.Symbol,
                        values=None) -> float:
    """The gain K > 0 at which a closed loop, stable for small K, first loses stability.

    ``char_poly`` is the closed-loop characteristic polynomial in ``s``, affine or polynomial in
    ``gain``. Stability is read from the signs of the Routh array's first column, and the
    candidate limits are the positive roots (in ``gain``) of its entries. Returns ``math.inf``
    when the loop is stable for every K > 0, and raises ``ValueError`` when it is not stable even
    for small K.

    See Also
    --------
    characteristic_polynomial : ``char_poly`` from an open loop.
    handson_lab.analysis.critical_gain : the same gain from the root locus, numerically.
    """
    poly = sp.expand(sp.sympify(char_poly).subs(substitutions(values, sp.sympify(char_poly))))
    leftover = poly.free_symbols - {s, gain}
    if leftover:
        raise ValueError(f"no value given for {', '.join(sorted(map(str, leftover)))}")
    column = [sp.together(e) for e in routh_array(poly, s)[:, 0]]
    candidates = set()
    for entry in column:
        num, den = sp.fraction(entry)
        for part in (num, den):
            if part.has(gain):
                for r in sp.Poly(part, gain).nroots(n=30):
                    if abs(sp.im(r)) < 1e-12 * max(1.0, abs(sp.re(r))) and sp.re(r) > 0:
                        candidates.add(float(sp.re(r)))
    fns = [sp.lambdify(gain, e, "math") for e in column]

    def stable(k: float) -> bool:
        vals = [f(k) for f in fns]
        return all(v > 0 for v in vals) or all(v < 0 for v in vals)

    bounds = sorted(candidates)
    probe = (bounds[0] / 2) if bounds else 1.0
    if not stable(probe):
        raise ValueError("the closed loop is unstable already for small gains")
    for k in bounds:
        if not stable(k * (1 + 1e-9)):
            return k
    return math.inf


def collected(expr: sp.Expr, s: sp.Symbol) -> sp.Expr:
    """``expr`` as one fraction with numerator and denominator collected in powers of ``s``."""
    num, den = sp.fraction(sp.cancel(sp.together(expr)))
    num, den = sp.collect(sp.expand(num), s), sp.collect(sp.expand(den), s)
    return sp.Mul(num, sp.Pow(den, -1, evaluate=False), evaluate=False)


def _poly_latex(coeffs, var: str, digits: int) -> str:
    terms = []
    order = len(coeffs) - 1
    for k, c in enumerate(coeffs):
        p = order - k
        if c == 0:
            continue
        mag = abs(c)
        txt = f"{mag:.{digits}g}"
        if "e" in txt:
            m, e = txt.split("e")
            txt = rf"{m} \cdot 10^{{{int(e)}}}"
        if p > 0 and math.isclose(mag, 1.0):
            txt = ""
        pw = "" if p == 0 else (var if p == 1 else f"{var}^{{{p}}}")
        sign = "-" if c < 0 else "+"
        terms.append((sign, f"{txt}\\,{pw}" if txt and pw else (txt or pw)))
    if not terms:
        return "0"
    first_sign, first = terms[0]
    out = ("-" if first_sign == "-" else "") + first
    for sign, t in terms[1:]:
        out += f" {sign} {t}"
    return out


def tf_latex(system, s: sp.Symbol | None = None, *, name: str | None = None,
             digits: int = 4) -> str:
    """LaTeX for a transfer function: a SymPy expression (collected in ``s``) or a
    ``control.TransferFunction`` (coefficients to ``digits`` significant figures)."""
    if isinstance(system, control.TransferFunction):
        from .analysis import tf_coefficients

        num, den = tf_coefficients(system)
        body = (rf"\frac{{{_poly_latex(list(num), 's', digits)}}}"
                rf"{{{_poly_latex(list(den), 's', digits)}}}")
    else:
        if s is None:
            raise ValueError("a SymPy expression needs its Laplace symbol s")
        num, den = sp.fraction(collected(system, s))
        body = rf"\frac{{{sp.latex(num)}}}{{{sp.latex(den)}}}"
    return f"{name} = {body}" if name else body


def show(system, s: sp.Symbol | None = None, *, name: str | None = None, digits: int = 4):
    """Display object (IPython ``Math``) for :func:`tf_latex`; in a notebook it renders."""
    from IPython.display import Math

    return Math(tf_latex(system, s, name=name, digits=digits))
