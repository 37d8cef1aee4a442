"""The docstring examples of every frf module run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["frf.frequency_response", "frf.spectral", "frf.uncertainty", "frf.grid", "frf.inputs",
           "frf.excitation", "frf.periodic", "frf.closed_loop"]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    if name != "frf.uncertainty" or result.attempted:
        assert result.attempted > 0
