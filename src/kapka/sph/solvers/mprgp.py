"""Bound-constrained conjugate gradients for DFSPH's pressure solves: MPRGP, modified
proportioning with reduced gradient projections (Dostál & Schöberl 2005, "Minimizing
quadratic functions subject to bound constraints with the rate of convergence and finite
termination", Comput. Optim. Appl. 30; Dostál 2009, "Optimal quadratic programming
algorithms", Alg. 5.8), with Jacobi scaling.

A DFSPH solver looks for kappa >= 0 whose velocity correction v -= dt G kappa leaves a residual
r = b - L kappa (the density solver's predicted compression, the divergence solver's
compression rate) that is zero where kappa > 0 and negative where kappa = 0: the projected
Jacobi iteration's fixed point. With D = G^T (kapka.sph.solvers.pressure_terms) the matrix
L = c dt G^T G is symmetric positive semi-definite, so that fixed point minimises
1/2 kappa^T L kappa - b^T kappa over kappa >= 0, which MPRGP does by conjugate gradients on the
particles with kappa > 0 (the free set), a step along the projected free gradient where a
conjugate gradient step would leave kappa >= 0 (the expansion step: one projected, relaxed
Jacobi iteration), and a proportioning step that frees particles of the bound set (kappa = 0,
still compressed) once their gradient outweighs the free set's. Scaled by the Jacobi
diagonal alpha / (c dt), a step costs what a Jacobi iteration costs: one application of L,
i.e. the two pair sums apply_kappa and velocity_divergence (an expansion step two).

Measured on the 3D dam break of ``kapka validate``'s solver cost (10,000 particles, 0.1 s,
the 0.01% default, one thread): 35.5 applications of L a step in the density solver against
62.7 Jacobi iterations, the same 24 steps, 7.8 s against 11.4 s; most steps are expansions
there (431 of 490), as the free set changes at the splashing surface. The 20-layer 2D column
at rest of ``kapka validate --quick``: 15.6 a step against 82.2 (whose solves run into their
cap), 525 steps against 990, within 1.1% of rho0 g (H - y) against 5.4%. Where it does not
help: a deep column at rest. The average density error is a position tolerance; at 40 layers
a solve that stops there leaves the column's slow pressure mode free, and the column bounced
and read up to 24% off rho0 g (H - y), where the Jacobi solves, approaching from below, read
1.9%; hence ``dfsph.linear_solver`` = "jacobi" stays the default.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Operator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def solve(
    v: np.ndarray,
    kappa: np.ndarray,
    r: np.ndarray,
    scaling: np.ndarray,
    operator: Operator,
    error_of: Callable[[np.ndarray], float],
    tolerance: float,
    min_iterations: int,
    max_iterations: int,
    step: float,
) -> tuple[int, float]:
    """MPRGP on kappa >= 0 (float64, updated in place) from residual r = b - L kappa (updated
    in place); ``operator(d)`` returns the velocity change -dt G d and L d, and the velocities
    v follow every step. ``scaling`` is the Jacobi diagonal (zero for a row left out),
    ``step`` the expansion step's length (the Jacobi relaxation). Stops when
    ``error_of(r)`` <= tolerance after at least ``min_iterations``; returns the iterations
    (applications of L) and the last error."""

    def free_gradient():
        """The Jacobi-scaled gradient on the free set (kappa > 0), zero on the bound set."""
        return np.where(kappa > 0, scaling * r, 0.0)

    iterations = 0
    direction = free_gradient()
    while True:
        error = error_of(r)
        if (error <= tolerance and iterations >= min_iterations) or iterations >= max_iterations:
            return iterations, error
        free = kappa > 0
        gradient = free_gradient()
        chopped = np.where(~free & (r > 0), scaling * r, 0.0)  # bound, and pushing to leave
        reduced = np.minimum(kappa / step, np.abs(gradient)) * np.abs(r)
        iterations += 1
        if chopped @ r > reduced[free].sum():  # proportioning: free the bound set's push
            du, q = operator(chopped)
            length = (r @ chopped) / (chopped @ q)
            _move(v, kappa, r, length, chopped, du, q)
            direction = free_gradient()
            continue
        if not direction.any():
            direction = gradient
        du, q = operator(direction)
        curvature = direction @ q
        if curvature <= 0.0:  # nothing left to gain along any direction
            return iterations, error
        length = (r @ direction) / curvature
        shrinking = np.flatnonzero(direction < 0)
        ratios = kappa[shrinking] / -direction[shrinking]
        feasible = ratios.min(initial=np.inf)
        if length <= feasible:  # conjugate gradient step
            _move(v, kappa, r, length, direction, du, q)
            np.maximum(kappa, 0.0, out=kappa)
            gradient = free_gradient()
            direction = gradient - (gradient @ q) / curvature * direction
            continue
        # expansion: to the bound, then a projected step along the free gradient
        _move(v, kappa, r, feasible, direction, du, q)
        kappa[shrinking[np.argmin(ratios)]] = 0.0  # the particle that reached the bound
        np.maximum(kappa, 0.0, out=kappa)
        projected = np.maximum(kappa + step * free_gradient(), 0.0) - kappa
        du, q = operator(projected)
        _move(v, kappa, r, 1.0, projected, du, q)
        np.maximum(kappa, 0.0, out=kappa)
        iterations += 1
        direction = free_gradient()


def _move(v, kappa, r, length, direction, du, q) -> None:
    """kappa += length direction, with its velocities and residual."""
    kappa += length * direction
    v += (length * du).astype(v.dtype)
    r -= length * q
