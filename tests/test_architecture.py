"""The architecture is checked, not only drawn: the import layers hold and the lint is clean.

The layers are the ``[tool.importlinter]`` contract in pyproject.toml (docs/architecture.md says
what each layer is for): a module imports only from the layers below it, lazy imports inside
functions included, with no exception listed. The lint (``[tool.ruff]``) catches unused and
undefined names and mutable defaults. Both tools are in the ``test`` extra.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    exe = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if exe is None:
        pytest.fail(f"{name} is not installed: pip install -e '.[test]'")
    return exe


def test_import_layers_hold_with_no_exceptions():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = cfg["contracts"]
    assert contract["type"] == "layers"
    assert "ignore_imports" not in contract and "unmatched_ignore_imports_alerting" not in contract
    # every module of the package sits in some layer (a new top-level module must be placed)
    layered = {m.strip() for layer in contract["layers"] for m in layer.split("|")}
    pkg = ROOT / "src" / "adaptarm"
    top = {f"adaptarm.{p.stem}" for p in pkg.glob("*.py") if p.stem not in ("__init__", "__main__")}
    top |= {f"adaptarm.{p.name}" for p in pkg.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert top <= layered, f"modules in no layer: {sorted(top - layered)}"
    out = subprocess.run([_tool("lint-imports")], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "1 kept, 0 broken" in out.stdout


def test_lint_is_clean():
    out = subprocess.run([_tool("ruff"), "check", "src", "tests", "tools", "examples", "--output-format", "concise"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-3000:]
