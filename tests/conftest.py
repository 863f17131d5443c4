"""Shared fixtures: the dtype under test, with x64 switched on only inside float64 tests;
two test workers (pytest-xdist, one test file per worker, the heaviest files first) when
xdist is installed and no ``-n`` was given; one JAX persistent compilation cache per run,
shared by the workers; XLA:CPU's faster-compiling emitters and LLVM at -O0
(:func:`rotjax.fast_cpu_compile`; the suite is bound by compiles, at small sizes) unless
``ROTJAX_XLA_DEFAULTS=1`` or ``XLA_FLAGS`` chooses them.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import jax
import jax.numpy as jnp
import pytest
from hypothesis import settings

from rotjax._compile import fast_cpu_compile, wanted

if wanted():
    # Before any computation starts the backend; the xdist workers inherit XLA_FLAGS.
    fast_cpu_compile(optimize_kernels=False)

_CACHE_ENV = "ROTJAX_TEST_COMPILATION_CACHE"
_OWN_CACHE = pytest.StashKey[str]()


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
    if not worker and _CACHE_ENV not in os.environ:
        # Set before the workers start, so that they inherit it: identical computations
        # compiled by both workers, or by several tests, are compiled once per run.
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="rotjax-test-jax-cache-")
        config.stash[_OWN_CACHE] = os.environ[_CACHE_ENV]
    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_unconfigure(config: pytest.Config) -> None:
    own = config.stash.get(_OWN_CACHE, None)
    if own is not None:  # this run's cache (about 50 MB): removed with the run
        shutil.rmtree(own, ignore_errors=True)
        os.environ.pop(_CACHE_ENV, None)


# Every file, the heaviest first (their --durations sums on this machine, one local run
# at 7bd4f0e; test_affine.py has lost about 40 s since): xdist's loadfile hands whole files
# to the workers in this order (its own reordering, by the number of tests in a file, is
# switched off in pytest_configure), so the last files to start are the shortest and
# neither worker idles long at the end. A file not listed runs last.
_HEAVY_FIRST = (
    "test_fit.py",  # 245 s
    "test_affine.py",  # 148 s
    "test_spline.py",  # 94 s
    "test_derivatives.py",  # 84 s
    "test_spline_derivatives.py",  # 80 s
    "test_sharding.py",  # 76 s
    "test_fuzz.py",  # 62 s
    "test_blend.py",  # 48 s
    "test_torque_minimal.py",  # 48 s
    "test_conversions.py",  # 47 s
    "test_measure.py",  # 46 s
    "test_interpolate.py",  # 36 s
    "test_audit.py",  # 31 s
    "test_dtypes.py",  # 28 s
    "test_banded.py",  # 22 s
    "test_dualquat.py",  # 20 s
    "test_cli.py",  # 20 s
    "test_quaternion.py",  # 18 s
    "test_wahba.py",  # 18 s
    "test_neighborhood.py",  # 17 s
    "test_examples.py",  # 13 s
    "test_torque_minimal_gradient.py",  # 11 s
    "test_losses.py",  # 6 s
    "test_so3.py",  # 5 s
    "test_skeleton.py",  # 5 s
    "test_checking.py",  # 4 s
    "test_data.py",  # 2 s
    "test_counterexamples.py",  # 2 s
    "test_compile.py",  # 1 s
    "test_errors.py",  # 1 s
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
