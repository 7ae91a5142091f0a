"""Neighbour lists kept over steps (kapka.sph.verlet): pruned, they are the pairs within h of
the particles now, as long as none moved more than half the skin."""

import numpy as np
import pytest

import kapka
from kapka.sph.grid import NeighbourSearch
from kapka.sph.material import Material
from kapka.sph.periodic import inverse
from kapka.sph.verlet import VerletLists


def _material(h, period=(0.0, 0.0, 0.0)):
    period = np.asarray(period, float)
    zero = dict.fromkeys(
        ("mass", "stiffness", "viscosity", "artificial_viscosity", "wall_viscosity", "sigma"), 0.0
    )
    inv = inverse(period)
    return Material(
        **zero, rest_density=1000.0, exponent=1.0, gravity_x=0.0, gravity_y=0.0, gravity_z=0.0,
        h=h, dimension=3, periodic=bool(period.any()), period_x=period[0], period_y=period[1],
        period_z=period[2], inverse_period_x=inv[0], inverse_period_y=inv[1],
        inverse_period_z=inv[2],
    )  # fmt: skip


def _pairs(x, h, period):
    d = x[:, None, :].astype(float) - x[None, :, :]
    period = np.asarray(period, float)
    safe = np.where(period > 0, period, 1.0)
    d -= np.where(period > 0, period * np.round(d / safe), 0.0)
    return [set(np.flatnonzero(row)) for row in (d * d).sum(-1) < h * h]


def _lists(points, h, skin, period=(0.0, 0.0, 0.0)):
    lists = VerletLists(np.zeros(3), np.ones(3), 3, h, skin, np.asarray(period, float))
    inside, order, start = lists.sort(points)
    assert inside.all()
    x = np.ascontiguousarray(points[order])
    nbr, count = lists.build(x, start, _material(h, period))
    return lists, x, nbr, count


@pytest.mark.parametrize("period", [(0.0, 0.0, 0.0), (1.0, 0.0, 1.0)])
def test_pruned_lists_are_the_pairs_within_h_until_a_particle_moves_half_the_skin(period):
    rng = np.random.default_rng(3)
    h, skin = 0.12, 0.1
    lists, x, nbr, count = _lists(rng.uniform(0.02, 0.98, (400, 3)).astype(np.float32), h, skin)
    assert [set(nbr[i, : count[i]]) for i in range(len(x))] == _pairs(x, h, (0, 0, 0))
    lists, x, nbr, count = _lists(x, h, skin, period)
    mat = _material(h, period)
    for _ in range(3):  # moves of up to 0.45 of the skin h in all from where the lists were made
        step = rng.normal(size=x.shape)
        step *= 0.15 * skin * h / np.linalg.norm(step, axis=1, keepdims=True)
        x += step.astype(np.float32)
        assert lists.current(x)
        nbr, count = lists.prune(x, mat)
        assert [set(nbr[i, : count[i]]) for i in range(len(x))] == _pairs(x, h, period)
    built = x - step.astype(np.float32)  # back to the last step's positions
    x[:] = built
    assert lists.current(x) and not lists.current(x.copy())  # another array: other particles
    lists.expire()
    assert not lists.current(x)
    lists, x, nbr, count = _lists(x, h, skin, period)
    x[7, 0] += 0.51 * skin * h  # more than half the skin from where the lists were made
    assert not lists.current(x)


def test_a_period_shorter_than_the_lists_reach_shrinks_the_skin():
    lists = VerletLists(np.zeros(3), np.ones(3), 3, 0.47, 0.1, np.array([1.0, 0.0, 0.0]))
    assert 0.0 <= lists.skin < 0.1 and 2 * lists.search.h < 1.0


def test_wcsph_keeps_its_lists_over_steps_and_matches_a_fresh_search():
    scene = kapka.load_scene("dam_break_2d", {"fluid.particle_radius": 0.004})
    sim = kapka.Simulation(scene)
    sim.compute_initial_density()
    for _ in range(40):
        sim.step()
    assert 1 <= sim.lists.builds < 20  # a full search only every few steps
    sim.find_neighbours()  # the lists of the next step's positions
    search = NeighbourSearch(sim.geometry, sim.h)  # the search of every step without lists
    x = sim.x
    inside, order, start = search.sort(x)
    assert inside.all()
    nbr, count = search.neighbours(x, np.ascontiguousarray(x[order]), start)
    fresh = [set(order[nbr[i, : count[i]]]) for i in range(len(x))]
    assert [set(sim.nbr[i, : sim.count[i]]) for i in range(len(x))] == fresh
