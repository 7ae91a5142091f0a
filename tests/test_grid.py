"""Neighbour search on the uniform grid equals brute force (property-based)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from kapka.sph.grid import CELLS_PER_SUPPORT, OUTSIDE, GridGeometry, NeighbourSearch, gather_rows


def brute_force(xq, xs, h):
    d2 = ((xq[:, None, :] - xs[None, :, :]) ** 2).sum(-1)
    return [set(np.nonzero(row < h * h)[0]) for row in d2]


def grid_neighbours(points, h, dimension, lower, upper):
    geometry = GridGeometry.covering(lower, upper, h / CELLS_PER_SUPPORT, dimension)
    search = NeighbourSearch(geometry, h, capacity=4)  # small: forces the regrow path
    inside, order, start = search.sort(points)
    sorted_points = np.ascontiguousarray(points[inside][order])
    nbr, count = search.neighbours(sorted_points, sorted_points, start)
    found = [set(nbr[i, : count[i]]) for i in range(len(sorted_points))]
    return sorted_points, found, inside


@st.composite
def clouds(draw):
    dimension = draw(st.sampled_from([2, 3]))
    n = draw(st.integers(1, 150))
    seed = draw(st.integers(0, 2**31))
    clustered = draw(st.booleans())
    rng = np.random.default_rng(seed)
    if clustered:  # a few tight clusters: many particles per cell
        centres = rng.uniform(0, 1, size=(3, 3))
        x = centres[rng.integers(0, 3, n)] + rng.normal(0, 0.02, size=(n, 3))
    else:
        x = rng.uniform(0, 1, size=(n, 3))
    # some particles exactly on the domain faces and corners
    edges = rng.integers(0, 2, size=(n, 3)).astype(float)
    on_edge = rng.uniform(size=n) < 0.2
    x[on_edge] = np.where(rng.uniform(size=(on_edge.sum(), 3)) < 0.5, edges[on_edge], x[on_edge])
    x = np.clip(x, 0.0, 1.0)
    if dimension == 2:
        x[:, 2] = 0.0
    h = draw(st.sampled_from([0.05, 0.13, 0.3]))
    return x.astype(np.float32), h, dimension


@settings(max_examples=60, deadline=None)
@given(clouds())
def test_grid_search_equals_brute_force(cloud):
    x, h, dimension = cloud
    lower, upper = [0.0] * dimension, [1.0 + 1e-6] * dimension
    sorted_points, found, inside = grid_neighbours(x, h, dimension, lower, upper)
    assert inside.all()
    assert found == brute_force(sorted_points, sorted_points, h)


@settings(max_examples=30, deadline=None)
@given(
    st.sampled_from([2, 3]),
    st.sampled_from([1 / 2, 1 / 3, 1 / 4, 0.37]),
    st.sampled_from([0.0, 0.5, 0.013]),
)
def test_grid_search_equals_brute_force_on_lattices_on_the_cell_faces(dimension, spacing, shift):
    """Lattices as scenes start from them: spacings a fraction of h, points on the cells'
    faces and pairs at exactly h."""
    h = 0.1
    axis = (np.arange(12) + shift) * spacing * h
    grids = np.meshgrid(*[axis] * dimension, indexing="ij")
    x = np.zeros((grids[0].size, 3))
    for a in range(dimension):
        x[:, a] = grids[a].ravel()
    x = x.astype(np.float32)
    upper = [float(axis[-1]) + 1e-6] * dimension
    sorted_points, found, inside = grid_neighbours(x, h, dimension, [0.0] * dimension, upper)
    assert inside.all()
    # a pair at exactly h is in or out by the rounding of its float32 distance: either is right
    inner = brute_force(sorted_points, sorted_points, h * (1 - 1e-5))
    outer = brute_force(sorted_points, sorted_points, h * (1 + 1e-5))
    assert all(a <= f <= b for a, f, b in zip(inner, found, outer, strict=True))


def test_points_outside_the_domain_are_flagged_not_indexed():
    geometry = GridGeometry.covering([0, 0, 0], [1, 1, 1], 0.25, 3)
    search = NeighbourSearch(geometry, 0.5)
    x = np.array(
        [[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [-0.1, 0.2, 0.2], [0.2, 0.2, np.nan]], np.float32
    )
    inside, order, start = search.sort(x)
    assert inside.tolist() == [True, False, False, False]
    assert len(order) == 1 and start[-1] == 1


def test_cross_set_search_matches_brute_force():
    rng = np.random.default_rng(3)
    fluid = rng.uniform(0, 1, size=(300, 3)).astype(np.float32)
    walls = rng.uniform(0, 1, size=(200, 3)).astype(np.float32)
    h = 0.15
    geometry = GridGeometry.covering([0, 0, 0], [1, 1, 1], h / CELLS_PER_SUPPORT, 3)
    search = NeighbourSearch(geometry, h)
    _, order, start = search.sort(walls)
    walls_sorted = np.ascontiguousarray(walls[order])
    nbr, count = search.neighbours(fluid, walls_sorted, start)
    assert [set(nbr[i, : count[i]]) for i in range(300)] == brute_force(fluid, walls_sorted, h)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([2, 3]), st.integers(0, 2**31))
def test_the_grid_covers_just_the_occupied_cells_and_queries_beyond_them_still_match(
    dimension, seed
):
    rng = np.random.default_rng(seed)
    h = 0.1
    cluster = rng.uniform(0.3, 0.5, size=(80, 3)).astype(np.float32)  # a corner of the domain
    queries = rng.uniform(0, 1, size=(120, 3)).astype(np.float32)  # anywhere in it
    if dimension == 2:
        cluster[:, 2] = queries[:, 2] = 0.0
    domain = GridGeometry.covering([0.0] * dimension, [1.0] * dimension, h / 2, dimension)
    search = NeighbourSearch(domain, h)
    _, order, start = search.sort(cluster)
    assert search.geometry.cell_count < domain.cell_count / 4
    assert start.shape[0] == search.geometry.cell_count + 1
    sorted_cluster = np.ascontiguousarray(cluster[order])
    nbr, count = search.neighbours(queries, sorted_cluster, start)
    assert [set(nbr[i, : count[i]]) for i in range(120)] == brute_force(queries, sorted_cluster, h)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 18), st.integers(1, 19), st.floats(0.0, 1.0))
def test_points_on_the_faces_of_the_cells_around_them_stay_in_the_sort(low, size, nudge):
    """The sort's block starts and ends at cells of the points' extremes: a point on such a
    cell's face, rounded either way, is still inside it."""
    cell = 0.05
    domain = GridGeometry.covering([0.0] * 3, [1.0] * 3, cell, 3)
    search = NeighbourSearch(domain, 2 * cell)
    top = min(low + size, 19)
    faces = (np.array([low, top], float) + np.array([0.0, nudge * 1e-7])) * cell
    x = np.array(np.meshgrid(faces, faces, faces)).reshape(3, -1).T.astype(np.float32)
    inside, order, start = search.sort(x)
    assert inside.all() and start[-1] == len(x)
    assert search.geometry.cell_count <= (top - low + 4) ** 3  # their cells, one more a side


def test_counting_sort_groups_cells_in_order():
    geometry = GridGeometry.covering([0, 0], [1, 1], 0.1, 2)
    search = NeighbourSearch(geometry, 0.2)
    rng = np.random.default_rng(0)
    x = np.zeros((500, 3), np.float32)
    x[:, :2] = rng.uniform(0, 1, size=(500, 2))
    _, order, start = search.sort(x)
    sorted_x = np.empty_like(x)
    gather_rows(x, order, sorted_x)
    grid = search.geometry  # the block of cells the points occupy
    local = np.floor((sorted_x[:, :2] - grid.origin[:2]) / 0.1)
    cell = local[:, 0] * grid.dims[1] + local[:, 1]
    assert np.all(np.diff(cell) >= 0)
    assert np.all(np.diff(order)[np.diff(cell) == 0] > 0)  # a cell keeps the points' order
    assert start[-1] == 500 and OUTSIDE == -1
    counts = np.bincount(cell.astype(int), minlength=grid.cell_count)
    np.testing.assert_array_equal(np.diff(start), counts)
    again = search.sort(x)  # the buffers are reused: the same answer again
    np.testing.assert_array_equal(again[1], order)
