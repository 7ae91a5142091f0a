"""Pressure solvers, one module per method, registered by the name a scene gives
(``simulation.solver``). The interface is :class:`~kapka.sph.solvers.base.Solver`; adding a
solver is adding its module and one entry here."""

from .base import Solver
from .dfsph import DFSPH
from .iisph import IISPH
from .wcsph import WCSPH

SOLVERS: dict[str, type[Solver]] = {
    "wcsph": WCSPH,
    "dfsph": DFSPH,
    "iisph": IISPH,
}
