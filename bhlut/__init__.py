"""bhlut: rasterization near a Schwarzschild black hole through a precomputed lookup texture.

Units: a = 1 (the Schwarzschild radius). Angles in radians unless a name ends in `_deg`.
"""

from .bvp import Solution, solve, validate
from .fileformat import TableFileError, load_table, save_table
from .mesh import Grid, MeshParams
from .table import Table, build

__all__ = ["Grid", "MeshParams", "Solution", "Table", "TableFileError", "build", "load_table",
           "save_table", "solve", "validate"]
