"""scripts/mutation_check.py: a deliberate algorithm bug is caught by the guard tests (D-TEST-1)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_truncation_mutation_is_caught():
    proc = subprocess.run(
        [sys.executable, "scripts/mutation_check.py", "--only=truncation-terminal"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.split()[:2] == ["truncation-terminal", "caught"]
