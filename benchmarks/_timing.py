"""Shared helpers for the rotjax benchmark scripts.

- :func:`time_calls` / :func:`time_call`: best-of-k wall time of a call of jitted
  functions, compiled and warmed up outside the timing, each call waited for with
  ``jax.block_until_ready``, samples interleaved across the functions compared.
- :func:`copy_kernel` / :func:`copy_rate`: a memory-copy rate (bytes read + written per
  second), the yardstick for memory-bandwidth bounds.
- :func:`machine_description`: CPU model, cores, JAX version and device, for headers.
- :func:`markdown_table`, :func:`format_time`, :func:`format_ratio`, :func:`parse_sizes`.

Nothing here imports rotjax, so any benchmark script can reuse it.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Call = tuple[Callable[..., Any], tuple[Any, ...]]


def _warm_and_size(fn: Callable[..., Any], args: tuple[Any, ...], min_time: float) -> int:
    """Compile and warm ``fn``; return how many calls make a sample of ``min_time``."""
    jax.block_until_ready(fn(*args))
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    once = time.perf_counter() - start
    return max(1, min(10_000, math.ceil(min_time / max(once, 1e-9))))


def time_calls(
    calls: Sequence[Call],
    repeats: int = 5,
    min_time: float = 0.02,
    max_time: float = 3.0,
) -> list[float]:
    """Best-of-``repeats`` seconds per call for each ``(fn, args)`` in ``calls``.

    Each ``fn`` should be jitted. It is called twice before timing (compilation and a
    warm call). A sample runs ``number`` calls back to back, every call waited for with
    ``jax.block_until_ready``, with ``number`` chosen so that a sample lasts at least
    ``min_time`` seconds (so microsecond calls are not lost in timer resolution); a
    result is the fastest sample divided by its ``number``.

    The samples are interleaved (one of each call per round), so that on a shared,
    noisy machine a burst of load hits all of them alike and their ratios stay
    meaningful. Rounds stop early, after at least 3, once ``max_time`` seconds per call
    have been spent on average, so that large sizes finish.
    """
    numbers = [_warm_and_size(fn, args, min_time) for fn, args in calls]
    best = [math.inf] * len(calls)
    spent = 0.0
    for r in range(max(1, repeats)):
        for i, ((fn, args), number) in enumerate(zip(calls, numbers, strict=True)):
            start = time.perf_counter()
            for _ in range(number):
                jax.block_until_ready(fn(*args))
            sample = time.perf_counter() - start
            best[i] = min(best[i], sample / number)
            spent += sample
        if r >= 2 and spent > max_time * len(calls):
            break
    return best


def time_call(
    fn: Callable[..., Any],
    *args: Any,
    repeats: int = 5,
    min_time: float = 0.02,
    max_time: float = 3.0,
) -> float:
    """Best-of-``repeats`` seconds per call of ``fn(*args)``; see :func:`time_calls`."""
    return time_calls([(fn, args)], repeats, min_time, max_time)[0]


def copy_kernel(n_floats: int = 1 << 25) -> tuple[Call, int]:
    """The copy-rate yardstick: a jitted ``x * 1.0001`` over ``n_floats`` float32 values
    (128 MiB by default, far larger than the caches), as ``((fn, args), bytes moved)``.

    A multiply by a constant other than 1 cannot be elided by XLA, and the output is a new
    buffer, so every element is read once and written once: ``8 · n_floats`` bytes. Time
    it among other calls with :func:`time_calls` to get a rate under the same load.
    """
    x = jnp.arange(n_floats, dtype=jnp.float32)
    f = jax.jit(lambda a: a * jnp.float32(1.0001))
    return (f, (x,)), 2 * n_floats * x.dtype.itemsize


def copy_rate(n_floats: int = 1 << 25, repeats: int = 7) -> float:
    """Bytes per second (read + written) of :func:`copy_kernel`, best of ``repeats``."""
    (f, args), nbytes = copy_kernel(n_floats)
    return nbytes / time_call(f, *args, repeats=repeats, max_time=5.0)


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo, else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine_description() -> list[str]:
    """Lines describing the machine and software, for a benchmark header."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 0
    devices = ", ".join(str(d) for d in jax.devices())
    lines = [
        f"CPU: {cpu_model()}; {os.cpu_count()} logical cores ({usable} usable)",
        f"Python {platform.python_version()}, JAX {jax.__version__}, NumPy {np.__version__}",
        f"JAX backend: {jax.default_backend()} ({devices})",
    ]
    flags = os.environ.get("XLA_FLAGS")
    if flags:
        lines.append(f"XLA_FLAGS={flags}")
    return lines


def format_time(seconds: float) -> str:
    """``12.3 µs``, ``4.56 ms``, ``1.23 s`` (three significant digits)."""
    if not math.isfinite(seconds):
        return "–"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def format_ratio(ratio: float) -> str:
    """``2.31×`` (three significant digits), or ``–`` when missing."""
    if not math.isfinite(ratio):
        return "–"
    return f"{ratio:.3g}×"


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table, columns padded for reading as plain text; the
    first column is left aligned, the others right aligned."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        padded = [
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ]
        return "| " + " | ".join(padded) + " |"

    rule = (
        "|"
        + "|".join(
            ":" + "-" * (w + 1) if i == 0 else "-" * (w + 1) + ":" for i, w in enumerate(widths)
        )
        + "|"
    )
    return "\n".join([line(headers), rule, *(line(r) for r in rows)])


def parse_sizes(text: str) -> list[int]:
    """``"1e3,1e4,100000"`` → ``[1000, 10000, 100000]``."""
    sizes = [int(float(s)) for s in text.split(",") if s.strip()]
    if not sizes or any(n < 1 for n in sizes):
        raise ValueError(f"--sizes: expected positive sizes such as 1e3,1e4; got {text!r}")
    return sizes


def size_label(n: int) -> str:
    """``10^6`` for powers of ten, else the number itself."""
    exponent = round(math.log10(n))
    return f"10^{exponent}" if 10**exponent == n else str(n)
