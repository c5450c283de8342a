"""Argument checks shared by the modules that take measured arrays and protocol numbers, and
by the ``handson-lab`` commands.

Each array and number check raises ``ValueError`` naming the argument, so that bad input fails
with a message that says which number was wrong. The commands' checks end a bad argument in one
line naming it (``parser.error``, exit status 2) and a refusal in one line too (:func:`fail`,
exit status 1), as :mod:`handson_lab.cli` describes.
"""

from __future__ import annotations

import inspect
import math
import os
import sys
from pathlib import Path

import numpy as np


def finite_array(x, name: str, ndim: int | None = 1) -> np.ndarray:
    """``x`` as a float array of ``ndim`` dimensions with finite values."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers") from None
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a


def positive(x, name: str) -> float:
    """``x`` as a float, if it is a finite number > 0."""
    if not (isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a positive number, got {x!r}")
    return float(x)


def defaults(fn, *names: str) -> dict:
    """The default values of ``fn``'s parameters ``names``: stated choices read from the code
    that runs them, for prose that quotes them."""
    params = inspect.signature(fn).parameters
    return {name: params[name].default for name in names}


# --- the commands' checks ---------------------------------------------------------------------

def fail(command: str, message: str) -> int:
    """A refusal: one line on stderr, exit status 1."""
    print(f"handson-lab {command}: {message}", file=sys.stderr)
    return 1


def warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def refusal(paths, force: bool, what=None) -> str | None:
    """Why the command stops: the first of ``paths`` that exists (``what(path)`` says what it
    is), unless ``force``; ``None`` if it may write."""
    there = [p for p in paths if p.exists()]
    if force or not there:
        return None
    first = there[0]
    about = f" ({what(first)})" if what else ""
    more = f" and {len(there) - 1} more file(s)" if len(there) > 1 else ""
    return (f"{first}{about}{more} already there, not written by this run; nothing written: "
            "give --force to replace")


def out_dir(parser, path: Path, flag: str = "--out") -> Path:
    """The output folder given as ``flag``, made if missing; a bad path is a bad argument."""
    if path.exists() and not path.is_dir():
        parser.error(f"{flag} {path}: not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"{flag} {path}: cannot make the folder ({exc.strerror or exc})")
    if not os.access(path, os.W_OK | os.X_OK):
        parser.error(f"{flag} {path}: the folder is not writable")
    return path


def check_notebooks(parser, paths: list[Path]) -> None:
    """Each of ``paths`` is a notebook nbformat reads; else a bad argument naming it."""
    try:
        import nbformat
    except ImportError:  # pragma: no cover - depends on the install
        raise SystemExit("this command needs nbformat: pip install 'handson-lab[key]'")
    for p in paths:
        if not p.is_file():
            parser.error(f"no such notebook: {p}")
        try:
            nbformat.read(p, as_version=4)
        except Exception as exc:  # nbformat raises several types for a file it cannot read
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            parser.error(f"{p}: not a readable notebook ({first})")
