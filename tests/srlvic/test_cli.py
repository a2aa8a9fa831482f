"""S38: the tools' flag checks are absl validators (srlvic.run.cli.require, lower_bound=), and what
they find is one line, exit 2, before any work."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from srlvic.run import cli

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.parametrize("absl, line", [
    ("flag --workdir=None: --workdir: required (root of the run directories)",
     "--workdir: required (root of the run directories)"),
    ("flags launcher=slurm, slurm_partition=None: --slurm_partition: required with "
     "--launcher=slurm", "--slurm_partition: required with --launcher=slurm"),
    ("flag --workers=-1: -1 is not a non-negative integer",
     "--workers=-1: -1 is not a non-negative integer"),
    ("flag --fps=0.0: must be in (0, 120]", "--fps=0.0: must be in (0, 120]"),
    ("Unknown command line flag 'nope'", "Unknown command line flag 'nope'"),
])
def test_absl_lines_read_as_the_tools_own(absl, line):
    assert cli._flag_line(absl) == line


@pytest.mark.parametrize("tool, args, line", [
    ("srlvic.evaluate", [], "--run: required (a trial directory)"),
    ("srlvic.evaluate", ["--run=x", "--episodes=0"], "--episodes=0: 0 is not a positive integer"),
    ("srlvic.export", ["--run=x"], "--out: required (the TorchScript file to write)"),
    ("srlvic.generalise", ["--run=x", "--out=y", "--generated=-1"],
     "--generated=-1: -1 is not a non-negative integer"),
    ("srlvic.safety_audit", ["--run=x", "--grid=0"], "--grid=0: 0 is not a positive integer"),
    ("srlvic.video", ["--run=x", "--width=100"],
     "--width=100: must be a multiple of 8 between 64 and 4096 (the video encoder's block size)"),
    ("srlvic.video", ["--run=x", "--fps=0"], "--fps=0.0: must be in (0, 120]"),
    ("srlvic.launch", [], "--config: required (e.g. --config=experiments/srl_vic.py:quick)"),
])
def test_a_flag_a_validator_refuses_is_one_line_exit_2(tmp_path, tool, args, line):
    env = dict(os.environ, PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-m", tool, *args], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, env=env)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == [f"error: {line}"]
    assert not any(tmp_path.iterdir())
