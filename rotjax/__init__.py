"""rotjax: 3D rotations in JAX, exact, batched and differentiable everywhere.

Quaternions are ``(..., 4)`` arrays, scalar first ``(w, x, y, z)``, Hamilton product;
see ``README.md`` and the conventions in the docstrings of each module.
"""

from rotjax import (
    affine,
    counterexamples,
    dualquat,
    fit,
    measure,
    reference,
    skeleton,
    spline,
    torque_minimal,
)
from rotjax._checking import checking
from rotjax._compile import fast_cpu_compile
from rotjax.blend import blend_log, blend_nlerp, mean_chordal, mean_karcher
from rotjax.conversions import (
    as_6d,
    as_9d,
    as_10d,
    as_axis_angle,
    as_davenport,
    as_euler,
    as_matrix,
    as_mrp,
    as_rotvec,
    as_xyzw,
    exp,
    from_6d,
    from_9d,
    from_10d,
    from_axis_angle,
    from_davenport,
    from_euler,
    from_matrix,
    from_mrp,
    from_rotvec,
    from_xyzw,
    log,
)
from rotjax.interpolate import (
    expmap_lerp,
    log_lerp,
    mrp_lerp,
    nlerp,
    nlerp_retime,
    onlerp,
    slerp,
)
from rotjax.losses import chordal_loss, geodesic_loss
from rotjax.neighborhood import align, expmap_neighbors, expmap_unwrap, unflip
from rotjax.quaternion import (
    angle,
    approx_equal,
    canonicalize,
    conjugate,
    distance,
    dot,
    identity,
    inverse,
    magnitude,
    multiply,
    normalize,
    power,
    random,
    rotate,
)
from rotjax.so3 import (
    hat,
    left_jacobian,
    left_jacobian_inverse,
    right_jacobian,
    right_jacobian_inverse,
    vee,
)
from rotjax.wahba import align_vectors

__version__ = "0.1.0"

__all__ = [
    "__version__",
    # algebra
    "multiply",
    "conjugate",
    "inverse",
    "normalize",
    "canonicalize",
    "rotate",
    "identity",
    "random",
    "dot",
    "angle",
    "distance",
    "magnitude",
    "power",
    "approx_equal",
    # Wahba
    "align_vectors",
    # losses
    "geodesic_loss",
    "chordal_loss",
    # conversions
    "as_matrix",
    "from_matrix",
    "as_rotvec",
    "from_rotvec",
    "log",
    "exp",
    "as_axis_angle",
    "from_axis_angle",
    "as_euler",
    "from_euler",
    "as_davenport",
    "from_davenport",
    "as_6d",
    "from_6d",
    "as_9d",
    "from_9d",
    "as_10d",
    "from_10d",
    "as_mrp",
    "from_mrp",
    "as_xyzw",
    "from_xyzw",
    # Lie helpers
    "hat",
    "vee",
    "left_jacobian",
    "right_jacobian",
    "left_jacobian_inverse",
    "right_jacobian_inverse",
    # two-key interpolants
    "slerp",
    "nlerp",
    "onlerp",
    "nlerp_retime",
    "expmap_lerp",
    "log_lerp",
    "mrp_lerp",
    # neighborhoods
    "align",
    "unflip",
    "expmap_neighbors",
    "expmap_unwrap",
    # blends
    "blend_nlerp",
    "blend_log",
    "mean_chordal",
    "mean_karcher",
    # the checked path
    "checking",
    # compile settings
    "fast_cpu_compile",
    # submodules (rotjax.audit is imported on use: `from rotjax import audit`)
    "measure",
    "affine",
    "dualquat",
    "fit",
    "counterexamples",
    "reference",
    "skeleton",
    "spline",
    "torque_minimal",
]
