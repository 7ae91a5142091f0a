"""Surface tension (``fluid.surface_tension`` = sigma, N/m): one module per model, each with

- ``title``: the paper;
- ``PAIRWISE``: whether its forces are equal and opposite pair forces (the momentum conserved)
  whose cohesion derives from a pair potential;
- ``ADHESION``: whether ``walls.adhesion`` (kapka.sph.boundary.adhesion) may go with it;
- ``strength(sigma, dimension, diameter, h, mass, volume)``: the model's own coefficient for
  sigma (particle mass and volume);
- ``accelerations(x, rho, nbr, count, mat, strength, work, out)``: the acceleration of every
  fluid particle into ``out`` (n, 3), ``work`` (n, 3) being scratch; the solvers add it to
  their non-pressure forces (kapka.sph.forces);
- ``energy(x, rho, nbr, count, mat, strength, work)``: its potential energy (J), which the
  energy budget counts.
"""

from . import akinci2013, becker2007, morris2000

# the default first: the continuum surface force, which rings a drop at Rayleigh's period
SURFACE_TENSIONS = {"morris2000": morris2000, "akinci2013": akinci2013, "becker2007": becker2007}
