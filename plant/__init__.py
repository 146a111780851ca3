"""The simulated pneumatic test bench of the paper (eqs 1-10, Table I).

``CylinderParams`` holds the parameters, :mod:`plant.physics` the equations (shared with
the CasADi NMPC through :func:`plant.physics.bind`), ``PneumaticCylinder`` the compiled
simulator (numba is imported on first construction, so ``import plant`` stays cheap).
"""

from .cylinder import PneumaticCylinder, SimulationResult
from .errors import PlantTypeError, PlantValueError
from .gantry import GantryResult, PneumaticGantry
from .params import HEAVY_BENCH, CylinderParams, SupplyParams

__all__ = ["CylinderParams", "HEAVY_BENCH", "PneumaticCylinder", "SimulationResult", "PlantTypeError",
           "PlantValueError", "PneumaticGantry", "GantryResult", "SupplyParams"]
