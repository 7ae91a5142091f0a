"""Boundary methods: how solid walls act on the fluid, one module per method.

A boundary method is a class built from the scene, the neighbour grid and the fluid's
constants, with

- ``x``: its particle positions (recorded for the viewers; none for a density map),
  ``find_neighbours(x)`` after every sort of the fluid particles, and ``count``: per fluid
  particle, how many of its wall neighbours act on it (0 far from every wall);
- ``keep_inside(x, v)`` after every step: stops any fluid particle that came closer to a solid
  than the method allows (where it needs to) and returns how many it stopped;
- ``volume_sums(x, out)``: sum_b V_b W_ib, the wall's share of rho_i / rho0;
- ``volume_and_gradient_sums(x, out, grad)``: that and sum_b V_b grad W_ib, for the
  incompressible solvers' pressure terms;
- ``forces(x, v, rho, p, mat, out)``: the wall's pressure push, friction and adhesion
  (``walls.adhesion``, kapka.sph.boundary.adhesion);
- ``adhesion_energy(x)``: the adhesion's potential energy (J), which the energy budget counts.

The three write ``out`` (and ``grad``) only where ``count`` > 0, and the fluid kernels read
them only there: most particles are far from a wall, and touching their rows cost the WCSPH
step 1% (measured on the 28k-particle dam break).

Each class says whether it builds the scene's mesh walls itself (``samples_meshes``; if
not, the simulation adds them as boundary particles, kapka.sph.boundary.combined) and names
itself: ``title`` (the scene field's description) and ``label`` (the
benchmark's rows). Register a new method in ``BOUNDARIES``; ``walls.method`` of a scene picks
it.
"""

from .akinci2012 import Akinci2012
from .koschier2017 import Koschier2017

BOUNDARIES = {"akinci2012": Akinci2012, "koschier2017": Koschier2017}
