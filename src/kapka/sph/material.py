"""The constants of one time step, passed to the compiled kernels as one small record."""

from typing import NamedTuple


class Material(NamedTuple):
    """Fluid constants and the step's gravity; a NamedTuple so Numba reads it in a kernel."""

    mass: float
    rest_density: float
    stiffness: float
    exponent: float  # 1 = linear EOS, else Tait exponent gamma
    viscosity: float  # nu times the Laplacian's lattice normalization (kapka.sph.viscosity)
    artificial_viscosity: float  # alpha c h of WCSPH's Monaghan 1992 term, 0 otherwise
    wall_viscosity: float
    gravity_x: float  # the gravity vector (m/s^2), z = 0 in 2D; three scalars because a
    gravity_y: float  # record holding a tuple cannot enter Numba's parallel loops
    gravity_z: float
    h: float
    sigma: float
    dimension: int
    periodic: bool = False  # any axis periodic (kapka.sph.periodic)
    period_x: float = 0.0  # the container's length along a periodic axis, else 0
    period_y: float = 0.0  # (kapka.sph.periodic)
    period_z: float = 0.0
    inverse_period_x: float = 0.0  # 1 / period, 0 where not periodic
    inverse_period_y: float = 0.0
    inverse_period_z: float = 0.0

    def with_gravity(self, gravity) -> "Material":
        """The same constants under another gravity vector."""
        gx, gy, gz = gravity
        return self._replace(gravity_x=gx, gravity_y=gy, gravity_z=gz)
