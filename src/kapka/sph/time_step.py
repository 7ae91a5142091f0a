"""Time integration: symplectic Euler and the adaptive time step.

The step size follows Monaghan (1992; 2005, Sec. 10.3) with the particle diameter D = 2 r as
length scale: an acoustic CFL condition dt <= lambda D / (c + |v|max), with c the EOS's speed
of sound (for the seed's default lambda D / |v|max alone a weakly compressible fluid is
unstable), a force bound dt <= 0.25 sqrt(D / |a|max) and a viscous bound dt <= 0.125 D^2 / nu,
all capped by the scene's maximum. DFSPH, incompressible, passes c = 0: lambda D / |v|max.
"""

import math

import numpy as np
from numba import njit

from .targets import two_targets


@njit(cache=True, fastmath=True, inline="always")
def symplectic_euler_of(i, x, v, a, dt):
    """v += dt a, then x += dt v (semi-implicit Euler, Koschier et al. 2019 Sec. 4)."""
    for c in range(3):
        v[i, c] += dt * a[i, c]
        x[i, c] += dt * v[i, c]


@two_targets(symplectic_euler_of)
@njit(cache=True, fastmath=True)
def symplectic_euler(x, v, a, dt):
    """Symplectic Euler for every particle; one thread on the CPU (:func:`max_norms`: why;
    two threads saved 0.04 ms a step at 100k particles)."""
    for i in range(x.shape[0]):
        symplectic_euler_of(i, x, v, a, dt)


@njit(cache=True)
def max_norms(v, a):
    """Largest |v| and |a| over all particles; NaN if any component is not finite.

    Compiled without fastmath, which would let the compiler assume that no NaN occurs, and
    for one thread, as are other loops that run through the particles once with little
    arithmetic and return a reduction: as a parallel loop with a reduction each cost 0.4-1 s
    more of a first run's compilation (23 s in all before), and two threads saved 0.07-0.2 ms
    a step at 100k particles.
    """
    v_max = 0.0
    a_max = 0.0
    for i in range(v.shape[0]):
        v2 = v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
        a2 = a[i, 0] ** 2 + a[i, 1] ** 2 + a[i, 2] ** 2
        if not (np.isfinite(v2) and np.isfinite(a2)):
            return np.nan, np.nan
        v_max = max(v_max, v2)
        a_max = max(a_max, a2)
    return math.sqrt(v_max), math.sqrt(a_max)


def stable_time_step(
    diameter: float,
    sound_speed: float,
    v_max: float,
    a_max: float,
    viscosity: float,
    cfl: float,
    max_dt: float,
) -> float:
    """The largest stable step for the current velocities and accelerations."""
    dt = max_dt
    if sound_speed + v_max > 0:
        dt = min(dt, cfl * diameter / (sound_speed + v_max))
    if a_max > 0:
        dt = min(dt, 0.25 * math.sqrt(diameter / a_max))
    if viscosity > 0:
        dt = min(dt, 0.125 * diameter * diameter / viscosity)
    return dt
