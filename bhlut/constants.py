"""The constants of the domain, the mesh and the renderer, defined once (units a = 1, the
Schwarzschild radius). The shaders get them as `#define`s generated from here
(`bhlut.encoding.glsl_defines`), never typed a second time."""

from __future__ import annotations

import math

R_MAX = 1000.0        # largest viewer and vertex radius of the API and of the table's viewer axis
V_LO = 1.0 + 1e-4     # lowest viewer radius with a texel (and of a renderer's observer)
R_BH = 1.0 + 1e-5     # the hole boundary of the mesh mappings (p closer is clamped to it)
FAR = 1e7             # radius of the far nodes (A.1's point at infinity, the "rel" circle y = 1)
P_MAX = 1e8           # table nodes are solved out to this vertex radius; past it: weak field
P_MIN = 1.0001        # the renderer draws no vertex closer to the horizon
B_WEAK = 30.0         # the weak-field branch only where the straight ray misses by this much
PHOTON_SPHERE = 1.5   # radius of the circular photon orbit
B_CRIT = 1.5 * math.sqrt(3.0)   # critical impact parameter 3 sqrt(3) / 2
NODE_BYTES = 16       # one RGBA32F texel (psi minus a base, gamma, d, e)

# The lensed sky (bhlut.sky_table): its table's grid over log(v - 1) and over x = log(psi - psi_c)
SKY_NV = 256          # viewer radii, V_LO to R_MAX
SKY_NX = 1024         # angles from the shadow's edge: psi - psi_c from SKY_DPSI_LO to pi - psi_c
SKY_DPSI_LO = 1e-6    # the table's nearest angle to the shadow's edge (closer: extrapolated)
SKY_STEPS = 96        # RK4 steps of each quadrature of a ray's swept angle
