"""One source, two targets: every particle loop of a GPU run is the CPU's, compiled twice.

A hot loop of kapka is written as the work of one iteration, ``body(m, *args)``, a Numba
``njit`` function, and a CPU loop that runs it over ``prange``. :func:`two_targets` wraps that
CPU loop: called with NumPy arrays it runs as before; called with device arrays (numba-cuda's,
on an NVIDIA GPU) it launches a CUDA kernel generated from the same body, one thread per
iteration, which numba-cuda compiles for the device (its CUDA target compiles ``njit``
functions called from a kernel as device functions). So the kernel math, the pair terms and
the boundary's integrals exist once.

A loop that adds something up (the particles a contact stopped, a solver's error) returns
its body's sum on both targets; on the GPU the threads add their share with an atomic add
(in another order than the CPU's for a float sum: equal up to round-off).

numba-cuda is an optional dependency (the ``gpu`` extra) imported only by a GPU run. Its CUDA
simulator (``NUMBA_ENABLE_CUDASIM=1``) runs the generated kernels in Python threads, and there
the body, which the simulator cannot compile, runs as compiled CPU code on the host arrays
behind the simulator's device arrays: what the simulator checks is the launch, the indexing
and the GPU-only kernels (kapka.sph.gpu_grid); :func:`ptx` checks that the bodies compile for
the device.
"""

from __future__ import annotations

import functools
import inspect
import os
from collections.abc import Callable

import numpy as np


class GpuUnavailable(RuntimeError):
    """No CUDA device (or no numba-cuda) for a run that asked for one."""


def simulated() -> bool:
    """Whether numba-cuda runs in its CUDA simulator."""
    return os.environ.get("NUMBA_ENABLE_CUDASIM", "0") == "1"


# Threads per block (the SPH loops are memory bound, any multiple of 32 will do on a GPU) and
# the most blocks a launch takes. The kernels loop with the grid's stride (Harris 2013, "CUDA
# pro tip: write flexible kernels with grid-stride loops"). On a GPU a launch takes a thread
# per iteration, so each thread runs one; the simulator runs every thread as a Python thread,
# so there one block of 32 threads shares out the iterations (tests/test_gpu.py: 9 min with a
# thread per iteration, 4.5 min so; 32 threads beat 4, 8 and 64).
THREADS, MOST_BLOCKS = (32, 1) if simulated() else (128, 2**31 - 1)


def blocks(n: int) -> int:
    """Blocks of THREADS threads for a grid-stride launch over n iterations."""
    return min(max((n + THREADS - 1) // THREADS, 1), MOST_BLOCKS)


@functools.cache
def cuda():
    """numba-cuda's ``cuda`` module, or GpuUnavailable saying what is missing."""
    try:
        from numba import cuda as module
    except ImportError as error:  # pragma: no cover - numba always has the name
        raise GpuUnavailable(f"numba-cuda is not installed ({error})") from None
    if not simulated():
        try:
            import numba_cuda  # noqa: F401  (the maintained CUDA target, not numba's old one)
        except ImportError:
            raise GpuUnavailable(
                "--device cuda needs numba-cuda: pip install 'kapka[gpu]'"
            ) from None
        if not module.is_available():
            raise GpuUnavailable("--device cuda: no CUDA GPU found (numba-cuda sees none)")
    return module


def on_device(value) -> bool:
    """Whether ``value`` is a device array (numba-cuda's, or the simulator's)."""
    return hasattr(value, "copy_to_host")


def empty(shape, dtype, like):
    """An uninitialised array on the target of the array ``like``."""
    if on_device(like):
        return cuda().device_array(shape, dtype)
    return np.empty(shape, dtype)


def zeros(shape, dtype, like):
    """A zero array on the target of the array ``like``."""
    if on_device(like):
        return cuda().to_device(np.zeros(shape, dtype))
    return np.zeros(shape, dtype)


def copy(values):
    """A copy of ``values`` on its target."""
    if on_device(values):
        out = cuda().device_array_like(values)
        out.copy_to_device(values)
        return out
    return values.copy()


def assign(out, values) -> None:
    """out[:] = values, both on the same target."""
    if on_device(out):
        out.copy_to_device(values)
    else:
        out[:] = values


def flatnonzero(values):
    """Indices of the non-zero entries of a 1D array, in order, on its target."""
    if on_device(values):
        from .gpu_grid import flatnonzero as on_gpu

        return on_gpu(values)
    return np.flatnonzero(values)


class TwoTargets:
    """A CPU loop and the CUDA kernel of the same body (see the module docstring)."""

    def __init__(self, cpu: Callable, body: Callable, trips: Callable, total: str | None):
        self.cpu = cpu
        self.body = body
        self.trips = trips
        self.total = total
        self.names = list(inspect.signature(body.py_func).parameters)[1:]
        functools.update_wrapper(self, cpu)

    def __call__(self, *args):
        if not any(on_device(a) for a in args):
            return self.cpu(*args)
        n = int(self.trips(*args))
        if n == 0:
            return 0 if self.total else None
        cu = cuda()
        total = None
        if self.total is not None:
            total = cu.to_device(np.zeros(1, self.total))
        self.kernel[blocks(n), THREADS](n, total if total is not None else 0, *args)
        return total.copy_to_host()[0].item() if total is not None else None

    @functools.cached_property
    def kernel(self):
        """The kernel, compiled for the device on its first launch."""
        return cuda().jit(fastmath=True)(self.source)

    @functools.cached_property
    def source(self) -> Callable:
        """The generated kernel as Python: the threads run body(m, *args) for every m < n
        with the grid's stride (adding its result to total[0] for a counting loop)."""
        from numba import cuda as cu

        names = ", ".join(self.names)
        call = f"body(m, {names})"
        if simulated():  # the body is CPU code: hand it the host arrays (module docstring)
            call = f"body(m, {', '.join(f'host({a})' for a in self.names)})"
        run = f"cuda.atomic.add(total, 0, {call})" if self.total else call
        source = (
            f"def kernel(n, total, {names}):\n"
            f"    for m in range(cuda.grid(1), n, cuda.gridsize(1)):\n        {run}\n"
        )
        scope = {"cuda": cu, "body": self.body, "host": _host_array}
        exec(compile(source, f"<{self.body.__name__} on the GPU>", "exec"), scope)
        return scope["kernel"]


def _host_array(value):
    """The NumPy array behind a simulated device array (the simulator's kernel arguments wrap
    it twice); any other value as it is."""
    item = getattr(value, "_item", None)
    return item._ary if item is not None else value


def two_targets(body: Callable, trips: Callable | None = None, total: str | None = None):
    """Decorator of a CPU loop over ``body``: ``trips(*args)`` is its trip count (the first
    argument's length unless given); ``total`` ("int64" or "float64"): the loop returns the
    sum of body's results, of that type."""
    trips = trips or (lambda first, *rest: first.shape[0])

    def wrap(cpu: Callable) -> TwoTargets:
        return TwoTargets(cpu, body, trips, total)

    return wrap


def ptx(loop: TwoTargets, types: tuple, cc=(9, 0)) -> str:
    """The PTX of ``loop``'s kernel for the argument ``types`` (numba types, after n and
    total), compiled for compute capability ``cc`` without a GPU (numba-cuda's NVVM only):
    proof that the body compiles for the device."""
    from numba import types as nt
    from numba.cuda import compile_ptx, dispatcher

    # the CUDA target asks the current device for its compute capability when it compiles
    # a called function; without a GPU that is the one asked for here
    current = dispatcher.get_current_device
    dispatcher.get_current_device = lambda: _Device(cc)
    try:
        total = getattr(nt, loop.total)[::1] if loop.total else nt.int64
        code, _ = compile_ptx(loop.source, (nt.int64, total, *types), cc=cc, fastmath=True)
    finally:
        dispatcher.get_current_device = current
    return code


class _Device:
    def __init__(self, cc):
        self.compute_capability = cc
