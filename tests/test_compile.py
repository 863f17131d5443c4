"""rotjax.fast_cpu_compile: what it adds to XLA_FLAGS, and when it leaves them alone."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import pytest

import rotjax
from rotjax import _compile


def test_adds_the_flag_to_the_environment_it_is_given():
    env = {}
    assert rotjax.fast_cpu_compile(env) is True
    assert env == {"XLA_FLAGS": rotjax._compile.FAST_CPU_COMPILE_FLAG}
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert rotjax.fast_cpu_compile(env) is True
    assert env["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=2",
                                        _compile.FAST_CPU_COMPILE_FLAG]
    # a second call, or a user's own choice of emitters, changes nothing
    assert rotjax.fast_cpu_compile(env) is False
    assert env["XLA_FLAGS"].count("fusion_emitters") == 1
    mine = {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"}
    assert rotjax.fast_cpu_compile(mine) is False
    assert mine == {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"}


def test_unoptimized_kernels_on_request():
    env = {"XLA_FLAGS": "--xla_backend_optimization_level=2"}
    # the user's optimization level stands; the emitters are still added
    assert rotjax.fast_cpu_compile(env, optimize_kernels=False) is True
    assert env["XLA_FLAGS"].split() == ["--xla_backend_optimization_level=2",
                                        _compile.FAST_CPU_COMPILE_FLAG]
    env = {}
    assert rotjax.fast_cpu_compile(env, optimize_kernels=False) is True
    assert env["XLA_FLAGS"].split() == [_compile.FAST_CPU_COMPILE_FLAG,
                                        _compile.UNOPTIMIZED_FLAG]
    assert rotjax.fast_cpu_compile(env, optimize_kernels=False) is False


def test_never_passes_a_flag_the_installed_jaxlib_does_not_know(monkeypatch):
    # XLA aborts the process on an unknown flag, so this check guards every later jaxlib
    assert not _compile._jaxlib_knows("xla_cpu_no_such_flag_rotjax_test")
    monkeypatch.setattr(_compile, "_jaxlib_knows", lambda name: False)
    env = {"XLA_FLAGS": "--a=1"}
    assert rotjax.fast_cpu_compile(env) is False
    assert env == {"XLA_FLAGS": "--a=1"}


def test_too_late_once_the_backend_has_started(monkeypatch):
    jnp.ones(1).block_until_ready()  # the backend is running now
    monkeypatch.setenv("XLA_FLAGS", "")
    assert rotjax.fast_cpu_compile() is False
    assert os.environ["XLA_FLAGS"] == ""


@pytest.mark.parametrize(("value", "wanted"), [("", True), ("0", True), ("1", False)])
def test_xla_defaults_switch(monkeypatch, value, wanted):
    monkeypatch.setenv("ROTJAX_XLA_DEFAULTS", value)
    assert _compile.wanted() is wanted


def _poly(x):
    return x * x + 1.0


def test_solver_jit_top_level_nested_and_unknown_option(monkeypatch):
    """The classic emitters as a compile option at top level (the executable asks for
    them), the outer jit's options when nested, and plain jit from the first call that
    a jaxlib without the option rejects, or when XLA_FLAGS chooses the emitters."""
    x = jnp.arange(3.0)
    monkeypatch.setenv("XLA_FLAGS", "")  # the suite's own flags choose the emitters
    f = _compile.solver_jit(_poly)
    assert f.__name__ == "_poly"
    assert jnp.array_equal(f(x), x * x + 1.0) and f._use_classic
    assert jnp.array_equal(jax.jit(lambda y: f(y) * 2.0)(x), 2.0 * (x * x + 1.0))
    # the option reaches XLA: an unknown one is rejected, and the wrapper falls back
    monkeypatch.setattr(_compile, "_FLAG_NAME", "xla_cpu_no_such_flag_rotjax_test")
    g = _compile.solver_jit(_poly)
    assert g._use_classic
    assert jnp.array_equal(g(x), x * x + 1.0) and not g._use_classic
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_no_such_flag_rotjax_test=true")
    h = _compile.solver_jit(_poly)  # XLA_FLAGS chooses: the option is not passed
    assert jnp.array_equal(h(x), x * x + 1.0) and h._use_classic
