"""Every notebook in examples/ runs (they are jupytext percent-format scripts) and writes what it says.

Oracle: each script's own exit status and output files, run in a fresh working directory.
"""
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


def test_there_are_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={"MPLBACKEND": "Agg", "PATH": "", **__import__("os").environ})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "# %%" in script.read_text()                       # percent format: cells a notebook can show
    assert any((tmp_path / "runs" / "examples").rglob("*.csv"))  # it ran and wrote its runs
