"""The examples in the docstrings run (on the installed package)."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil

import pytest

import trailersim

#: trailersim.gym needs its extra (gymnasium); tests/test_gym.py fails without it in CI
_NO_GYM = importlib.util.find_spec("gymnasium") is None
#: trailersim.studio needs its extra (starlette, uvicorn); tests/test_studio.py fails without it
#: in CI
_NO_STUDIO = importlib.util.find_spec("starlette") is None

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(trailersim.__path__, "trailersim.")
    if not m.name.startswith("trailersim.bench.")  # the peers import optional packages
    and not (_NO_GYM and m.name.startswith("trailersim.gym"))
    and not (_NO_STUDIO and m.name.startswith("trailersim.studio"))
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
