"""The examples run headless."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import HANG_LIMIT_S

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs_headless(script, tmp_path):
    """Each example exits 0 with --headless and prints something."""
    args = [sys.executable, str(script), "--headless"]
    if "--out" in script.read_text():
        args += ["--out", str(tmp_path)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=HANG_LIMIT_S, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
