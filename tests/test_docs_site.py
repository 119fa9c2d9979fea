"""The documentation site (mkdocs-material + mkdocstrings, extra ``docs``) builds with warnings as
errors, and its API reference is generated from the docstrings of the public modules."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_site_builds_strict_with_the_api_reference(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                        "-d", str(site)], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"}, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    ref = (site / "reference" / "controllers" / "index.html").read_text()
    for name in ("RBFTaskSpaceController", "NullSpace", "RealtimeStepper", "export_c"):
        assert name in ref, name
    assert "MujocoArm" in (site / "reference" / "robots" / "index.html").read_text()
    assert (site / "controllers" / "index.html").is_file() and (site / "index.html").is_file()
