import doctest
import importlib

import pytest

MODULES = [
    "bearing_frequencies",
    "spectrum",
    "envelope",
    "orders",
    "poincare",
    "orbit",
    "features",
    "speed",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(f"rotor_twin.analysis.{name}")
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0
    assert res.failed == 0
