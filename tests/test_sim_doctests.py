"""The examples in the simulation modules' docstrings run and give what they say."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["robot", "controllers", "device", "matlog", "experiments",
                                  "calibration"])
def test_docstring_examples(name):
    mod = importlib.import_module(f"handson_lab.{name}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
