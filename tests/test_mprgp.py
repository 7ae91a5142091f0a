"""Projected conjugate gradients (kapka.sph.solvers.mprgp) for DFSPH's pressure solves: the
bound-constrained problem solved to its optimality conditions, and a 3D dam break solved to
the same tolerance in a fraction of the Jacobi iterations."""

import numpy as np
import pytest

import kapka
from kapka.sph.solvers import mprgp


def projected_gauss_seidel(matrix, b, sweeps=5_000):
    """The reference: kappa >= 0 with b - L kappa <= 0 and kappa (b - L kappa) = 0."""
    kappa = np.zeros(len(b))
    for _ in range(sweeps):
        for i in range(len(b)):
            kappa[i] = max(kappa[i] + (b[i] - matrix[i] @ kappa) / matrix[i, i], 0.0)
    return kappa


def test_mprgp_meets_the_bound_constrained_optimality_conditions():
    """A symmetric positive definite L of condition ~1e3 and a b of both signs, so that part
    of kappa ends on its bound: kappa >= 0, r <= 0 where kappa = 0, r = 0 where kappa > 0."""
    rng = np.random.default_rng(7)
    n = 20
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    matrix = q @ np.diag(np.geomspace(1.0, 1e3, n)) @ q.T
    b = rng.normal(size=n)
    kappa, r = np.zeros(n), b.copy()
    v = np.zeros((n, 3), np.float32)

    def operator(direction):
        return np.zeros((n, 3), np.float32), matrix @ direction

    def optimality_error(r):
        return float(np.where(kappa > 0, np.abs(r), np.maximum(r, 0.0)).max())

    iterations, error = mprgp.solve(
        v, kappa, r, 1.0 / np.diag(matrix), operator, optimality_error, 1e-10, 2, 1000, 0.5
    )
    assert error <= 1e-10 and iterations < 300
    assert (kappa >= 0).all() and 0 < (kappa == 0).sum() < n  # some bound, some free
    np.testing.assert_allclose(r, b - matrix @ kappa, atol=1e-9)  # r kept with kappa
    np.testing.assert_allclose(kappa, projected_gauss_seidel(matrix, b), atol=1e-8)


def dam_break(linear_solver):
    scene = kapka.load_scene(
        "dam_break",
        {
            "simulation.solver": "dfsph",
            "dfsph.linear_solver": linear_solver,
            "fluid.particle_radius": 0.012,
            "simulation.duration": 0.1,
        },
    )
    errors, iterations = [], []

    def on_frame(frame, sim):
        if frame.index:
            errors.append(frame.density_error)
            iterations.append(frame.iterations)

    stats = kapka.simulate(scene, on_frame=on_frame)
    assert stats.status == "completed" and stats.particles_lost == 0
    return stats.steps, np.mean(errors), np.mean(iterations)


def test_mprgp_solves_a_dam_break_in_a_fraction_of_the_jacobi_iterations():
    """The 3D dam break of ``kapka validate``'s solver cost (10,000 particles, 0.1 s) at the
    0.01% default: measured 24 steps each, 35.5 applications of L a step in the density solver
    against 62.7 Jacobi iterations (each one application)."""
    jacobi, cg = dam_break("jacobi"), dam_break("mprgp")
    assert cg[0] <= jacobi[0] * 1.1  # as many steps
    assert cg[1] < 1e-4 * 1.2  # the tolerance kept (average density error)
    assert cg[2] < 0.7 * jacobi[2], f"{cg[2]:.1f} against {jacobi[2]:.1f} iterations a step"


def test_the_gpu_refuses_mprgp_in_one_line():
    from kapka.gpu_simulation import gpu_problem

    scene = kapka.load_scene("dam_break", {"simulation.solver": "dfsph"})
    assert gpu_problem(scene) is None
    scene = kapka.load_scene(
        "dam_break", {"simulation.solver": "dfsph", "dfsph.linear_solver": "mprgp"}
    )
    assert "dfsph.linear_solver = mprgp" in gpu_problem(scene)


def test_an_unknown_linear_solver_is_refused_by_name():
    with pytest.raises(kapka.SceneError, match="dfsph.linear_solver"):
        kapka.load_scene("dam_break", {"dfsph.linear_solver": "gmres"})
