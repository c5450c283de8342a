"""Placeholders for the results of exercises a student has not done yet.

See Also
--------
handson_lab.student : the student edition, whose placeholder cell binds them.
"""

from __future__ import annotations

__all__ = ["Unsolved", "unsolved"]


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

    Called by the placeholder cell of the student edition with ``into=globals()``. Each
    placeholder's class is named for it ("G_full, not computed yet: do pre-lab 3 first"), so
    that a library's type check that names the type it got ("a python-control system is
    needed, got ...") names the exercise too.
    """
    for name in names.split():
        cls = type(f"{name}, not computed yet: do {exercise} first", (Unsolved,),
                   {"__slots__": (), "__module__": __name__})
        into[name] = cls(name, exercise)
