"""Shared fixtures: the dtype under test, with x64 switched on only inside float64 tests;
two test workers (pytest-xdist, one test file per worker, the heaviest files first) when
xdist is installed and no ``-n`` was given; XLA:CPU's faster-compiling emitters and LLVM at -O0
(:func:`rotjax.fast_cpu_compile`; the suite is bound by compiles, at small sizes) unless
``ROTJAX_XLA_DEFAULTS=1`` or ``XLA_FLAGS`` chooses them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest
from hypothesis import settings

from rotjax._compile import fast_cpu_compile, wanted

if wanted():
    # Before any computation starts the backend; the xdist workers inherit XLA_FLAGS.
    fast_cpu_compile(optimize_kernels=False)

# No persistent compilation cache: in a whole run (two workers) it was hit 24 times and
# saved under a second, while writing its 495 entries, keying and looking up 5 477
# compiles took 35 s (timed in jax's compilation_cache functions, one local run).


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    worker = hasattr(config, "workerinput")
    if not worker and config.pluginmanager.hasplugin("xdist"):
        # The suite is bound by XLA compiles, one core each: two workers on two cores,
        # each test file in one worker (its compiled functions shared). `-n 0` or
        # `-p no:xdist` runs it in one process.
        if config.option.numprocesses is None and not config.option.tx:
            config.option.numprocesses = 2
            config.option.tx = ["popen"] * 2
            config.option.dist = "loadfile"
            # keep _HEAVY_FIRST's order: xdist otherwise sorts the files by their number
            # of tests, which sent test_sharding.py (2 tests, 76 s) and test_fit.py (245 s)
            # late in the run
            config.option.loadscopereorder = False


# Every file, the heaviest first (their --durations=0 sums, one local run at 7f8c235):
# xdist's loadfile hands whole files to the workers in this order (its own reordering, by
# the number of tests in a file, is switched off in pytest_configure), so the last files
# to start are the shortest and neither worker idles long at the end. A file not listed
# runs last.
_HEAVY_FIRST = (
    "test_fit.py",  # 138 s
    "test_affine.py",  # 137 s
    "test_spline_derivatives.py",  # 109 s
    "test_derivatives.py",  # 80 s
    "test_spline.py",  # 77 s
    "test_sharding.py",  # 64 s
    "test_fuzz.py",  # 52 s
    "test_blend.py",  # 49 s
    "test_conversions.py",  # 45 s
    "test_measure.py",  # 45 s
    "test_interpolate.py",  # 42 s
    "test_banded.py",  # 36 s
    "test_torque_minimal.py",  # 35 s
    "test_audit.py",  # 31 s
    "test_dualquat.py",  # 28 s
    "test_dtypes.py",  # 23 s
    "test_cli.py",  # 23 s
    "test_quaternion.py",  # 22 s
    "test_neighborhood.py",  # 20 s
    "test_lie.py",  # 15 s
    "test_examples.py",  # 13 s
    "test_torque_minimal_gradient.py",  # 12 s
    "test_wahba.py",  # 11 s
    "test_losses.py",  # 6 s
    "test_so3.py",  # 4 s
    "test_skeleton.py",  # 3 s
    "test_checking.py",  # 2.5 s
    "test_data.py",  # 2.3 s
    "test_counterexamples.py",  # 1.4 s
    "test_errors.py",  # 0.9 s
    "test_matrix.py",  # 0.8 s
    "test_compile.py",  # 0.7 s
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(_HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable otherwise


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
