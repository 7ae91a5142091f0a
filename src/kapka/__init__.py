"""kapka: a fast smoothed particle hydrodynamics fluid simulator.

import kapka
scene = kapka.load_scene("dam_break_2d", {"fluid.viscosity": 1e-4})
stats = kapka.simulate(scene, "run.nk", on_frame=lambda frame, sim: print(frame.time))
with kapka.Recording.open("run.nk") as rec:
    last = rec.frame(-1)
table = kapka.sweep("hydrostatic", {"fluid.viscosity": [0.01, 0.02]})  # pandas, on Dask
"""

__version__ = "0.1.0"

from .recording import Recording, RecordingError, RecordingWriter  # noqa: E402
from .runner import simulate  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402
from .simulation import Frame, RunStats, Simulation, SimulationBlowup  # noqa: E402
from .sweeps import sweep  # noqa: E402

__all__ = [
    "Frame",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "RunStats",
    "Scene",
    "SceneError",
    "Simulation",
    "SimulationBlowup",
    "load_scene",
    "simulate",
    "sweep",
    "__version__",
]
