"""The markers that tests/conftest.py sets: what a module, a test, a helper it calls or a module-level
skip mark imports or looks up, and the SLOW list, whose every entry must name an existing test."""

import textwrap

from .conftest import SLOW, TESTS, _function_markers, _parsed

SOURCE = '''
import importlib.util
import pytest
from specdepth.io import read_depth
torch = pytest.importorskip("torch")
needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray")

def _render():
    pytest.importorskip("bpy")

def _twice():
    _render()

def test_plain():
    assert read_depth

@needs_ray
def test_marked():
    pass

def test_through_helpers():
    _twice()
'''


def test_markers_come_from_imports_skips_and_helpers(tmp_path):
    path = tmp_path / "test_example.py"
    path.write_text(textwrap.dedent(SOURCE))
    module, named, _ = _parsed(path)
    assert module == {"torch"} and named["needs_ray"] == {"ray"}
    assert _function_markers(path, "test_plain") == set()
    assert _function_markers(path, "test_marked") == {"ray"}
    assert _function_markers(path, "test_through_helpers") == {"blender"}


def test_every_slow_entry_names_a_test():
    for entry in SLOW:
        file, test = entry.split("::")
        path = TESTS / file
        assert path.is_file(), f"SLOW: {entry}: no {path}"
        assert test.split("[")[0] in _parsed(path)[2], f"SLOW: {entry}: no such test"
