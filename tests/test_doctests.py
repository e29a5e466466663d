"""The examples in the library's docstrings are run, so that they stay true."""

import doctest
import importlib
import pkgutil

import pytest

import vislam_lib

MODULES = sorted(m.name for m in pkgutil.walk_packages(vislam_lib.__path__, "vislam_lib.")
                 if ".templates" not in m.name and m.name != "vislam_lib.__main__")


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
