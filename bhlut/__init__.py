"""bhlut: rasterization near a Schwarzschild black hole through a precomputed lookup texture.

Units: a = 1 (the Schwarzschild radius). Angles in radians unless a name ends in `_deg`.
"""

from .builder import at_viewer, build, build_layers
from .bvp import Solution, solve, validate
from .encoding import Base, Interpolation, Mapping
from .fileformat import TableFileError, load_table, save_table
from .mesh import Grid, MeshParams
from .table import Layer, Table

__all__ = ["Base", "Grid", "Interpolation", "Layer", "Mapping", "MeshParams", "Solution", "Table",
           "TableFileError", "at_viewer", "build", "build_layers", "load_table", "save_table",
           "solve", "validate"]
