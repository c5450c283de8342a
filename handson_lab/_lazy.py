"""Lazy re-exports for the packages' ``__init__`` modules (PEP 562).

A package of this library names its public objects once, in the submodule that defines them,
and re-exports them from its ``__init__``: ``from handson_lab.robot import Robot`` works, but the
submodule is imported only when a name of it is first asked for. That keeps ``import
handson_lab`` (and ``import handson_lab.models``) fast: SymPy, python-control, SciPy and
matplotlib load only with the first name that needs them.
"""

from __future__ import annotations

import importlib
import sys


def lazy_exports(package: str, table: dict[str, tuple[str, ...]]) -> tuple:
    """``(__getattr__, __dir__, __all__)`` for the ``__init__`` of ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    table : mapping of str to tuple of str
        Submodule name -> the public names it defines (its ``__all__``). A submodule is itself
        an attribute of the package (``handson_lab.robot.engine``). A name that starts with a
        dot is a module elsewhere in the library, relative to ``package``
        (``"..models.environments"``), whose names this package re-exports.
    """
    owner = {}
    for sub, names in table.items():
        for name in names:
            if name in owner:
                raise ImportError(f"{package}: {name!r} is exported by both {owner[name]!r} "
                                  f"and {sub!r}")
            owner[name] = sub

    def load(sub: str):
        return importlib.import_module(sub if sub.startswith(".") else f".{sub}", package)

    def __getattr__(name: str):
        if name in table and not name.startswith("."):
            return load(name)
        if name not in owner:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(load(owner[name]), name)
        setattr(sys.modules[package], name, value)   # the next lookup is a plain attribute
        return value

    def __dir__() -> list[str]:
        subs = (sub for sub in table if not sub.startswith("."))
        return sorted({*vars(sys.modules[package]), *subs, *owner})

    return __getattr__, __dir__, sorted(owner)
