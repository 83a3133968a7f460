"""The architecture in .importlinter holds: the layers, bpy only under scene/blender, torch only
under nets, no import cycle between sibling modules or packages; and no import is exempted."""

import configparser
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / ".importlinter"


def test_contracts_exempt_no_import():
    config = configparser.ConfigParser()
    config.read(CONFIG)
    contracts = [s for s in config.sections() if s.startswith("importlinter:contract:")]
    assert {"importlinter:contract:layers", "importlinter:contract:bpy", "importlinter:contract:torch",
            "importlinter:contract:acyclic"} <= set(contracts)
    assert not [s for s in contracts if config.has_option(s, "ignore_imports")]


def test_import_contracts_hold():
    lint = Path(sys.executable).with_name("lint-imports")
    if not lint.exists():
        pytest.skip("import-linter is not installed (the [dev] extra)")
    run = subprocess.run([str(lint), "--no-cache", "--no-logo", str(CONFIG)], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "4 kept, 0 broken" in run.stdout
