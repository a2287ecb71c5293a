"""The encoding registry: how a table order's texels are laid out and read, in one place.

A layer of a table (one ray order) is read through three choices:

- `Mapping`: the plane mapping of the mesh (`bhlut.mesh`): `A1`, the paper's Appendix A.1
  (u, theta_c), or `REL` ((p - r_bh) / (p - r_bh + v), theta);
- `Base`: what the psi channel is stored minus (the lookup adds it back): `RAW` nothing,
  `FLAT` the flat-space psi (`geodesic.flat_psi`), `SHADOW` the shadow's radius
  (`geodesic.shadow_psi`), `BENT` the flat-space psi bent towards the escape cone
  (`geodesic.bent_psi`);
- `Interpolation`: `LINEAR` (trilinear, eight texels), `CUBIC_V` (Catmull-Rom along the viewer
  axis, the slice past an edge clamped to it; read only) or `CUBIC_V_EX` (the same with that
  slice extrapolated quadratically, so every cell reproduces quadratics; 16 texels).

Each choice is an enum whose value is its name in files and whose `code` is the integer the
shaders switch on; `glsl_defines` writes those codes and the shared constants
(`bhlut.constants`) into the shader source, so GLSL never types them twice. `ENCODINGS` names
the presets a whole table was written with (`ENCODING` is written now; the others are read).
Every consumer asks a table's layers, never a global default; an unknown name raises
`ValueError` naming it.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp

from . import constants, geodesic


class _Choice(enum.Enum):
    """An enum whose members are (file name, GLSL code)."""

    def __new__(cls, name: str, code: int):
        obj = object.__new__(cls)
        obj._value_ = name
        obj.code = code
        return obj

    @classmethod
    def parse(cls, value) -> "_Choice":
        """The member named `value` (a member passes through); ValueError naming it else."""
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            known = ", ".join(m.value for m in cls)
            raise ValueError(f"unknown {cls.__name__.lower()} {value!r} (known: {known})") from None

    def __str__(self) -> str:
        return self.value


class Mapping(_Choice):
    A1 = ("a1", 0)
    REL = ("rel", 1)


class Base(_Choice):
    RAW = ("raw", 0)
    FLAT = ("flat", 1)
    SHADOW = ("shadow", 2)
    BENT = ("bent", 3)

    def psi(self, v, p, theta):
        """The base psi of samples (added to the interpolated channel)."""
        if self is Base.FLAT:
            return geodesic.flat_psi(v, p, theta)
        if self is Base.BENT:
            return geodesic.bent_psi(v, geodesic.flat_psi(v, p, theta))
        if self is Base.SHADOW:
            return geodesic.shadow_psi(v)
        return jnp.zeros_like(jnp.asarray(v))

    def at_nodes(self, v, p, theta, u, theta_c):
        """The base psi of nodes (`mesh.node_position` outputs): as `psi`, but the flat-space
        psi at the A.1 viewer edge u = 0 is its limit there, pi - theta_c."""
        if self is Base.FLAT:
            return flat_at_nodes(v, p, theta, u, theta_c)
        if self is Base.BENT:
            return geodesic.bent_psi(v, flat_at_nodes(v, p, theta, u, theta_c))
        return self.psi(v, p, theta)


class Interpolation(_Choice):
    LINEAR = ("linear", 0)
    CUBIC_V = ("cubic-v", 1)
    CUBIC_V_EX = ("cubic-v-ex", 2)

    @property
    def viewer_cubic(self) -> bool:
        """Catmull-Rom along the viewer axis (four viewer slices a sample)."""
        return self is not Interpolation.LINEAR


def flat_at_nodes(v, p, theta, u, theta_c):
    """Flat-space psi of nodes; at the A.1 viewer edge (u = 0) its limit pi - theta_c."""
    edge = u == 0  # (the vertex is the viewer there: keep atan2(0, 0) out of derivatives)
    return jnp.where(edge, jnp.pi - theta_c,
                     geodesic.flat_psi(v, jnp.where(edge, 2.0 * v, p), theta))


# The presets a whole table is written with: per order (mapping, base, interpolation).
ENCODINGS = {   # the older ones are still read
    "flat1": {1: (Mapping.A1, Base.FLAT, Interpolation.LINEAR),
              2: (Mapping.A1, Base.RAW, Interpolation.LINEAR)},
    "flat1-rel2": {1: (Mapping.A1, Base.FLAT, Interpolation.LINEAR),
                   2: (Mapping.REL, Base.SHADOW, Interpolation.LINEAR)},
    "flat1cv-rel2": {1: (Mapping.A1, Base.FLAT, Interpolation.CUBIC_V),
                     2: (Mapping.REL, Base.SHADOW, Interpolation.LINEAR)},
    "bent1-rel2-cvx": {1: (Mapping.A1, Base.BENT, Interpolation.CUBIC_V_EX),
                       2: (Mapping.REL, Base.SHADOW, Interpolation.CUBIC_V_EX)},
}
ENCODING = "bent1-rel2-cvx"  # written


def check_encoding(name) -> str:
    """`name` if it is a known preset; ValueError naming it else."""
    if name not in ENCODINGS:
        raise ValueError(f"unknown encoding {name!r} (known: {', '.join(ENCODINGS)})")
    return name


def preset(order: int, encoding: str = ENCODING) -> tuple:
    """(Mapping, Base, Interpolation) of an order in a preset."""
    layers = ENCODINGS[check_encoding(encoding)]
    if order not in layers:
        raise ValueError(f"encoding {encoding!r} has no order {order!r}")
    return layers[order]


def mapping_of(order: int, encoding: str = ENCODING) -> Mapping:
    """The plane mapping an order is written on."""
    return preset(order, encoding)[0]


def glsl_defines() -> str:
    """`#define` lines of the GLSL codes of every choice and of the shared constants."""
    lines = [f"#define BHLUT_{kind.__name__.upper()}_{m.name} {m.code}"
             for kind in (Mapping, Base, Interpolation) for m in kind]
    for name in ("R_MAX", "V_LO", "R_BH", "P_MAX", "P_MIN", "B_WEAK", "PHOTON_SPHERE",
                 "B_CRIT", "SKY_NV", "SKY_NX", "SKY_DPSI_LO"):
        lines.append(f"#define BHLUT_{name} {float(getattr(constants, name))!r}")
    return "\n".join(lines) + "\n"
