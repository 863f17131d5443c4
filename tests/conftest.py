"""Shared fixtures: the dtype under test, with x64 switched on only inside float64 tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest
from hypothesis import settings

settings.register_profile("rotjax", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("rotjax")


@pytest.fixture(params=["float32", "float64"])
def dtype(request):
    """Run the test in float32 and in float64 (x64 enabled for the test's duration)."""
    if request.param == "float64":
        with jax.enable_x64(True):
            yield jnp.float64
    else:
        yield jnp.float32


@pytest.fixture
def x64():
    """x64 on for the test's duration (float64 comparisons with scipy)."""
    with jax.enable_x64(True):
        yield jnp.float64


@pytest.fixture
def debug_nans():
    """``jax.debug_nans`` on for the test's duration."""
    with jax.debug_nans(True):
        yield
