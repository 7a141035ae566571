"""Compilation options shared by the physics kernels.

The hot functions take only preallocated arrays and never allocate, so numba's reference
counting of array arguments (two atomic operations per array per call) is pure overhead:
``_nrt=False`` compiles them without it, which roughly halves the cost of a right-hand-side
evaluation. Functions that allocate (e.g. ``static_residual``) keep the default.

``INLINE`` is for the small functions of the inner loop (force laws, angles, kinematics,
the right-hand side): numba compiles every ``@njit`` function on its own and calls it through
a pointer, passing each array as its whole descriptor on the stack, which costs about as
much as a small body. ``inline="always"`` splices the function into its caller at numba's IR
level instead, so LLVM optimises across it.
"""

from typing import Any

JIT: dict[str, Any] = {"cache": True, "_nrt": False}
INLINE: dict[str, Any] = {**JIT, "inline": "always"}
