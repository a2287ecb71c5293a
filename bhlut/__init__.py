"""bhlut: rasterization near a Schwarzschild black hole through a precomputed lookup texture.

Units: a = 1 (the Schwarzschild radius). Angles in radians unless a name ends in `_deg`.
"""

from .bvp import Solution, solve, validate

__all__ = ["Solution", "solve", "validate"]
