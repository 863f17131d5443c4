"""The examples run: ``examples/rotation_regression.py`` for a few steps of every output
representation, and its jax.scipy comparison, with the table written."""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_rotation_regression_runs_a_few_steps(tmp_path, capsys):
    mod = _load("rotation_regression")
    results = mod.main(["--steps", "3", "--batch", "8", "--test-size", "64",
                        "--log-every", "1", "--out", str(tmp_path)])
    assert list(results) == list(mod.REPRESENTATIONS)
    for err in results.values():
        assert err.shape == (64,)
        assert np.all(np.isfinite(err)) and np.all((err >= 0) & (err <= 180 + 1e-3))
    out = capsys.readouterr().out
    # rotjax's gradient from a zero-initialised head is finite at every step
    assert "- rotjax: first non-finite gradient at step none of 3; parameters finite" in out
    assert "- jax.scipy.spatial.transform: first non-finite gradient at step" in out
    table = (tmp_path / "rotation_regression.md").read_text()
    assert table.count("\n| ") == len(mod.REPRESENTATIONS) + 1
