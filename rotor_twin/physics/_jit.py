"""Compilation options shared by the physics kernels.

The hot functions take only preallocated arrays and never allocate, so numba's reference
counting of array arguments (two atomic operations per array per call) is pure overhead:
``_nrt=False`` compiles them without it, which roughly halves the cost of a right-hand-side
evaluation. Functions that allocate (e.g. ``static_residual``) keep the default.
"""

JIT = {"cache": True, "_nrt": False}
