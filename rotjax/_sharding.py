"""Independent tracks on arrays sharded over their batch axes.

A spline whose construction solves a system per track (``C2Spline``'s Newton solve, the
torque-minimal Levenberg–Marquardt solve) runs it through lineax and optimistix, whose
internals (``vmap`` of solves, closure conversion, scans carried from unsharded zeros) do
not type-check on arrays sharded over explicit mesh axes (``jax.make_mesh``'s default).
The tracks are independent, so :func:`map_tracks` runs such a function per device on its
own tracks (``jax.shard_map``, the per-device arrays unsharded inside), which is also the
parallel schedule one wants: no communication at all. On auto mesh axes XLA's sharding
propagation handles those internals, and the call is left as it is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P


def axis_names(entry: Any) -> tuple:
    """The mesh axis names of one ``PartitionSpec`` entry (None, a name or a tuple)."""
    return () if entry is None else entry if isinstance(entry, tuple) else (entry,)


def batch_spec(x: Any, batch_ndim: int) -> tuple[Any, tuple] | None:
    """``(mesh, spec of the first batch_ndim axes)`` when ``x`` (an array or a tracer) is
    sharded over some of those axes on explicit mesh axes; None otherwise (unsharded, or
    sharded in auto mode, where XLA's propagation handles every operation)."""
    if batch_ndim == 0 or not hasattr(x, "shape"):
        return None
    try:
        # a concrete array's own sharding (its mesh has devices); a tracer's type
        sharding = x.sharding if isinstance(x, jax.Array) and not isinstance(
            x, jax.core.Tracer) else jax.typeof(x).sharding
    except (TypeError, AttributeError):
        return None
    if not isinstance(sharding, NamedSharding):
        return None
    spec = tuple(sharding.spec)[:batch_ndim]
    spec += (None,) * (batch_ndim - len(spec))
    names = [n for s in spec for n in axis_names(s)]
    types = dict(zip(sharding.mesh.axis_names, sharding.mesh.axis_types, strict=True))
    if not names or any(types[n] != jax.sharding.AxisType.Explicit for n in names):
        return None
    return sharding.mesh, spec


def map_tracks(fn: Callable, batched: Sequence[Any], shared: Sequence[Any],
               batch_ndim: int) -> Any:
    """``fn(*batched, *shared)``, where every array of ``batched`` and every output has
    the same ``batch_ndim`` leading batch axes and the tracks are independent.

    When one of ``batched`` is sharded over its batch axes on explicit mesh axes (the
    first such sets the spec),
    ``fn`` runs once per device on that device's tracks (``jax.shard_map``; ``batched``
    resharded to the same batch spec, ``shared`` replicated), and every output comes back
    sharded like the input; otherwise it is a plain call.

    Call it inside a ``jit`` (every caller in rotjax does): an eager ``shard_map`` runs
    its body op by op, each operation compiled and dispatched on its own (a spline's
    sampling at sharded times took 0.5–2 s a call that way, 16 tracks on 8 CPU devices,
    against 1–2 ms jitted).
    """
    found = next((f for f in (batch_spec(b, batch_ndim) for b in batched) if f is not None),
                 None)
    if found is None:
        return fn(*batched, *shared)
    mesh, spec = found
    specs = tuple(P(*spec) for _ in batched) + tuple(P() for _ in shared)
    args = tuple(jax.sharding.reshard(a, NamedSharding(mesh, s))
                 for a, s in zip((*batched, *shared), specs, strict=True))
    mapped = jax.shard_map(lambda *a: fn(*a), mesh=mesh, in_specs=specs, out_specs=P(*spec),
                           check_vma=False)
    return mapped(*args)
