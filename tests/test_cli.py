"""The command line: ``--version``, the demo, the missing-matplotlib message, and
``python -m rotjax`` (the audit itself: tests/test_audit.py)."""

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
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "rotate(q, x)" in out and "[0. 1. 0.]" in out
    assert "as_rotvec(q)" in out and "1.570796" in out


def test_plot_without_matplotlib_says_so(monkeypatch, capsys, tmp_path):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("no matplotlib")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    assert main(["audit", "--plot", str(tmp_path)]) == 2
    assert "needs matplotlib" in capsys.readouterr().err


def test_python_dash_m():
    done = subprocess.run(
        [sys.executable, "-m", "rotjax", "--version"], capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == f"rotjax {rotjax.__version__}"
