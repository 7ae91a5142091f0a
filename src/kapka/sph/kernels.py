"""Cubic spline smoothing kernel W and its gradient (Koschier et al. 2019, Eq. 4).

With support radius h and q = |r| / h:

    W(r) = s_d * (6 (q^3 - q^2) + 1)   for 0 <= q <= 1/2
           s_d * 2 (1 - q)^3           for 1/2 < q <= 1
           0                           otherwise

    s_1 = 4 / (3 h),  s_2 = 40 / (7 pi h^2),  s_3 = 8 / (pi h^3).

The gradient is grad W = s_d r / (|r| h) * dW/dq, written here as a scalar factor times r so
that a caller multiplies it by the pair's difference vector without dividing by |r| itself.
W computes in float64; the gradient in the precision of its arguments (float32 in the
accelerations' pair loop); particle arrays are float32.

The kernel every SPH sum of kapka uses is chosen once, at the end of this module
(``kernel_w``, ``kernel_grad_factor``, ``kernel_constant``); the other modules import those
names only. Numba's cache does not follow such a change into the modules that call them:
clear ``__pycache__`` after switching the kernel.
"""

import math

import numpy as np
from numba import njit


def cubic_constant(dimension: int, h: float) -> float:
    """Normalisation s_d of the cubic spline in 1, 2 or 3 dimensions (support radius h)."""
    if dimension == 1:
        return 4.0 / (3.0 * h)
    if dimension == 2:
        return 40.0 / (7.0 * math.pi * h * h)
    if dimension == 3:
        return 8.0 / (math.pi * h**3)
    raise ValueError(f"dimension must be 1, 2 or 3, not {dimension}")


@njit(cache=True, fastmath=True)
def cubic_w(r, inv_h, sigma):
    """W at distance r >= 0 (inv_h = 1/h, sigma = s_d)."""
    q = r * inv_h
    if q <= 0.5:
        return sigma * (6.0 * (q * q * q - q * q) + 1.0)
    if q <= 1.0:
        t = 1.0 - q
        return sigma * 2.0 * t * t * t
    return 0.0


# The gradient's constants are float32 (exact, but for the 1e-12 guard) so that it computes in
# the precision of its arguments: float32 in the accelerations' pair loop (kapka.sph.forces),
# float64 wherever an argument is.
_ZERO, _HALF, _ONE, _TWO, _THREE, _SIX = (np.float32(c) for c in (0, 0.5, 1, 2, 3, 6))
_AT_ZERO = np.float32(1e-12)


@njit(cache=True, fastmath=True)
def cubic_grad_factor(r, inv_h, sigma):
    """Scalar g with grad W(r_vec) = g * r_vec, for |r_vec| = r (zero at r = 0 and r >= h)."""
    q = r * inv_h
    if r <= _AT_ZERO or q > _ONE:
        return _ZERO
    if q <= _HALF:
        dwdq = _SIX * q * (_THREE * q - _TWO)
    else:
        t = _ONE - q
        dwdq = -_SIX * t * t
    return sigma * dwdq * inv_h / r


@njit(cache=True, fastmath=True)
def cubic_tail_moment(r, inv_h, sigma):
    """int_r^h s W(s) ds, the pair potential behind a force proportional to x_ij W_ij
    (zero for r >= h; in closed form from the two pieces of the spline)."""
    q = r * inv_h
    if q >= 1.0:
        return 0.0
    if q >= 0.5:
        t = 1.0 - q
        moment = 2.0 * (t**4 / 4.0 - t**5 / 5.0)
    else:
        moment = 0.06875 - (1.2 * q**5 - 1.5 * q**4 + 0.5 * q * q) + 0.01875
    return sigma * moment / (inv_h * inv_h)


# The smoothing kernel of every SPH sum in kapka, chosen in this one place.
kernel_w = cubic_w
kernel_grad_factor = cubic_grad_factor
kernel_tail_moment = cubic_tail_moment
kernel_constant = cubic_constant
