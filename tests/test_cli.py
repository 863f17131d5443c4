"""The command line: ``rotjax --version`` and the demo, in-process and as ``python -m``."""

from __future__ import annotations

import subprocess
import sys

import pytest

import rotjax
from rotjax.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"rotjax {rotjax.__version__}"


def test_demo_prints_conversions(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "rotate(q, x)" in out and "[0. 1. 0.]" in out
    assert "as_rotvec(q)" in out and "1.570796" in out
    assert main(["demo"]) == 0


def test_python_dash_m():
    done = subprocess.run(
        [sys.executable, "-m", "rotjax", "--version"], capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == f"rotjax {rotjax.__version__}"
