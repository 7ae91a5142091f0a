"""The numerical core: arrays in, arrays out, no I/O and no printing.

Every hot loop is a Numba kernel over float32 struct-of-arrays particle data. The small
per-pair functions (kernel, viscosity, surface tension terms) are plain ``@njit`` functions so
that a future CUDA backend can call the same math.
"""

import os

import numba

# Numba's threading layer: OpenMP first. Where a TBB library is installed (conda, or Debian's
# libtbb12 that ParaView and Blender pull in) Numba would otherwise pick TBB, whose spinning
# workers made a small 2D run (hydrostatic scene, 0.3 s) 12x slower on two cores (6.1 s
# instead of 0.5 s) and no large run faster. NUMBA_THREADING_LAYER still overrides this.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


def kernels_are_cached() -> bool:
    """Whether Numba's on-disk cache holds the compiled kernels (so a run starts in seconds).

    Reads Numba's cache index, which is empty when missing or older than the source; any
    doubt answers False, which only costs a message.
    """
    from . import forces, grid

    try:
        return all(
            kernel._cache._cache_file._load_index()
            for kernel in (grid.build_neighbour_lists, forces.accelerations)
        )
    except Exception:  # a private Numba API: never let it break a run
        return False
