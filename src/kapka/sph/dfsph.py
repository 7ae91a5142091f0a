"""Divergence-free SPH (Bender & Koschier 2015, SCA; 2017, IEEE TVCG 23(3)).

Two pressure solvers per step keep the fluid incompressible at time steps many times those of
WCSPH (2017, Algorithm 2, in SPlisHSPlasH's order):

1. with the positions of the step, the densities rho_i and the factor
   alpha_i = 1 / (|sum_j V_j grad W_ij|^2 + sum_j |V_j grad W_ij|^2)  (2017, Eq. 12,
   volumes V_j = m_j / rho0, wall particles in the first sum only);
2. the divergence solver drives D rho / Dt to zero (2017, Eq. 15-17);
3. non-pressure forces, the CFL time step, v* = v + dt a;
4. the density solver drives the predicted density rho* = rho + dt D rho / Dt to rho0
   (2017, Eq. 9-11);
5. x += dt v*.

Both solvers are Jacobi iterations on a pressure-like field kappa (m^2/s^2) whose velocity
correction is v_i -= dt (sum_j V_j (kappa_i + kappa_j) grad W_ij + sum_b V_b kappa_i grad W_ib),
stopped once the average error is below the tolerance (at least ``MIN_ITERATIONS``). kappa is
kept non-negative (a projected Jacobi iteration, so that a free surface never pulls), and each
solver's kappa of the last step warm-starts the next (2017, Sec. 4.3). The fluid's pressure is
p_i = rho0 kappa_i of the density solver.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import cubic_grad_factor, cubic_w

MIN_ITERATIONS = 2  # as SPlisHSPlasH's minIterations
RELAXATION = 0.5  # Jacobi relaxation omega, as IISPH uses it (Ihmsen et al. 2014, Sec. 3.2)


@njit(cache=True, parallel=True, fastmath=True)
def density_factor_and_gradients(
    x, nbr, count, xb, vb, bnbr, bcount, volume, inv_h, sigma, rho_ratio, alpha, grad, wall_grad
):
    """In one pass over the neighbours: rho_i / rho0 by summation, the DFSPH factor alpha_i,
    V_j grad W_ij of every fluid pair (grad[i, k]) and sum_b V_b grad W_ib (wall_grad[i]).
    Stored once a step, the gradients turn every solver iteration into multiply-adds."""
    for i in prange(x.shape[0]):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        ratio = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            d0, d1, d2 = xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2]
            r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            ratio += volume * cubic_w(r, inv_h, sigma)
            g = volume * cubic_grad_factor(r, inv_h, sigma)
            grad[i, k, 0] = g * d0
            grad[i, k, 1] = g * d1
            grad[i, k, 2] = g * d2
            g0 += g * d0
            g1 += g * d1
            g2 += g * d2
            squares += g * g * (d0 * d0 + d1 * d1 + d2 * d2)
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for k in range(bcount[i]):
            b = bnbr[i, k]
            d0, d1, d2 = xi0 - xb[b, 0], xi1 - xb[b, 1], xi2 - xb[b, 2]
            r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            ratio += vb[b] * cubic_w(r, inv_h, sigma)
            g = vb[b] * cubic_grad_factor(r, inv_h, sigma)
            w0 += g * d0
            w1 += g * d1
            w2 += g * d2
        wall_grad[i, 0] = w0
        wall_grad[i, 1] = w1
        wall_grad[i, 2] = w2
        rho_ratio[i] = ratio
        g0 += w0
        g1 += w1
        g2 += w2
        denominator = g0 * g0 + g1 * g1 + g2 * g2 + squares
        alpha[i] = 1.0 / denominator if denominator > 1e-9 else 0.0


@njit(cache=True, parallel=True, fastmath=True)
def velocity_divergence(v, nbr, count, grad, wall_grad, out):
    """D(rho/rho0)/Dt = sum_j V_j (v_i - v_j) . grad W_ij + v_i . sum_b V_b grad W_ib."""
    for i in prange(v.shape[0]):
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        total = vi0 * wall_grad[i, 0] + vi1 * wall_grad[i, 1] + vi2 * wall_grad[i, 2]
        for k in range(count[i]):
            j = nbr[i, k]
            total += (
                grad[i, k, 0] * (vi0 - v[j, 0])
                + grad[i, k, 1] * (vi1 - v[j, 1])
                + grad[i, k, 2] * (vi2 - v[j, 2])
            )
        out[i] = total


@njit(cache=True, parallel=True, fastmath=True)
def kappa_update(source, alpha, scale, kappa_step, kappa_total):
    """One relaxed, projected Jacobi iteration: kappa_total += RELAXATION source alpha scale,
    kept >= 0 (a free surface must not pull); kappa_step is the change to apply."""
    for i in prange(source.shape[0]):
        new = max(kappa_total[i] + RELAXATION * source[i] * alpha[i] * scale, 0.0)
        kappa_step[i] = new - kappa_total[i]
        kappa_total[i] = new


@njit(cache=True, parallel=True, fastmath=True)
def apply_kappa(v, nbr, count, grad, wall_grad, kappa, dt):
    """v_i -= dt (sum_j (kappa_i + kappa_j) V_j grad W_ij + kappa_i sum_b V_b grad W_ib)."""
    for i in prange(v.shape[0]):
        ki = kappa[i]
        a0 = ki * wall_grad[i, 0]
        a1 = ki * wall_grad[i, 1]
        a2 = ki * wall_grad[i, 2]
        for k in range(count[i]):
            s = ki + kappa[nbr[i, k]]
            a0 += s * grad[i, k, 0]
            a1 += s * grad[i, k, 1]
            a2 += s * grad[i, k, 2]
        v[i, 0] -= dt * a0
        v[i, 1] -= dt * a1
        v[i, 2] -= dt * a2


class DFSPH:
    """The two DFSPH solvers and their warm-start state; ``solve_*`` return iterations."""

    def __init__(
        self,
        volume: float,
        h: float,
        sigma: float,
        max_error: float,
        max_divergence_error: float,
        max_iterations: int,
        full_neighbourhood: int,
    ):
        self.volume, self.inv_h, self.sigma = volume, 1.0 / h, sigma
        self.full_neighbourhood = full_neighbourhood  # neighbours (self included) inside
        self.max_error = max_error
        self.max_divergence_error = max_divergence_error
        self.max_iterations = max_iterations
        self.kappa_density = np.zeros(0, np.float32)
        self.kappa_divergence = np.zeros(0, np.float32)
        self.rho_ratio = np.zeros(0, np.float32)
        self.alpha = np.zeros(0, np.float32)
        self.density_error = 0.0
        self.divergence_error = 0.0
        self.grad = np.empty((0, 0, 3), np.float32)  # V_j grad W_ij per neighbour pair
        self.wall_grad = np.empty((0, 3), np.float32)  # sum_b V_b grad W_ib per particle

    def carried(self) -> list[str]:
        """Per-particle arrays that must follow the particles when they are reordered."""
        return ["kappa_density", "kappa_divergence"]

    def prepare(self, x, nbr, count, xb, vb, bnbr, bcount) -> None:
        n = x.shape[0]
        if self.rho_ratio.shape[0] != n:
            self.rho_ratio = np.empty(n, np.float32)
            self.alpha = np.empty(n, np.float32)
        for name in self.carried():
            if getattr(self, name).shape[0] != n:
                setattr(self, name, np.zeros(n, np.float32))
        capacity = nbr.shape[1]
        if self.grad.shape[0] < n or self.grad.shape[1] != capacity:
            self.grad = np.empty((n, capacity, 3), np.float32)
            self.wall_grad = np.empty((n, 3), np.float32)
        density_factor_and_gradients(
            x,
            nbr,
            count,
            xb,
            vb,
            bnbr,
            bcount,
            self.volume,
            self.inv_h,
            self.sigma,
            self.rho_ratio,
            self.alpha,
            self.grad,
            self.wall_grad,
        )

    def solve_divergence(self, x, v, neighbours, dt: float) -> int:
        """Make the velocity field divergence-free (error below max_divergence_error / dt)."""
        return self._solve(x, v, neighbours, dt, self.kappa_divergence, density=False)

    def solve_density(self, x, v, neighbours, dt: float) -> int:
        """Make the predicted density equal to the rest density (error below max_error)."""
        return self._solve(x, v, neighbours, dt, self.kappa_density, density=True)

    def _solve(self, x, v, neighbours, dt, kappa_total, density: bool) -> int:
        nbr, count = neighbours[:2]
        args = (nbr, count, self.grad, self.wall_grad)
        n = x.shape[0]
        if n == 0:
            return 0
        # A particle with under half the neighbours of one inside the fluid (spray, thin
        # sheets) has a near-singular alpha; the divergence solver leaves it alone, like
        # SPlisHSPlasH's rule (20 neighbours in 3D, 7 in 2D; here half of the lattice's 27
        # and 9).
        deficient = None if density else count < self.full_neighbourhood / 2
        if deficient is not None:
            kappa_total[deficient] = 0.0
        if kappa_total.any():  # warm start with the last step's pressure
            apply_kappa(v, *args, kappa_total, dt)
        step = np.empty(n, np.float32)
        source = np.empty(n, np.float32)
        # kappa = error * alpha / dt^2 (density) or rate * alpha / dt (divergence)
        scale = 1.0 / (dt * dt) if density else 1.0 / dt
        tolerance = self.max_error if density else self.max_divergence_error
        iterations = 0
        while True:
            velocity_divergence(v, *args, source)
            if density:  # predicted compression rho*/rho0 - 1
                source = self.rho_ratio - 1.0 + dt * source
                error = float(np.maximum(source, 0.0).mean())
            else:  # compression rate, as a density error per step
                source[deficient] = 0.0
                error = float(np.maximum(source, 0.0).mean()) * dt
            if (error <= tolerance and iterations >= MIN_ITERATIONS) or (
                iterations >= self.max_iterations
            ):
                break
            kappa_update(
                source.astype(np.float32, copy=False), self.alpha, scale, step, kappa_total
            )
            apply_kappa(v, *args, step, dt)
            iterations += 1
        if density:
            self.density_error = error
        else:
            self.divergence_error = error
        return iterations
