"""The repository's scripts outside the package (``benchmarks/``, ``tools/``, ``data/``),
loaded as modules for the tests that check them."""

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def load_script(relative: str, name: str | None = None):
    """The script at ``REPO / relative`` as a module, registered in ``sys.modules`` under
    ``name`` (default: the file's stem) so that its dataclasses and pickles can find it."""
    path = REPO / relative
    name = name or path.stem
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)
    spec.loader.exec_module(module)
    return module
