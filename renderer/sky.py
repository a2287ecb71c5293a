"""The sky behind the scene: which backdrop (`Sky`), its image, and the sky table it is seen
through (`bhlut.sky_table`, kept in the store).

Kinds: "none" (the flat background colour), "grid" (lines of latitude and longitude every
15 deg of the world's axes, z up: the clearest picture of the lensing; the equator yellow, the
meridian through +x red), "stars" (a procedural field of about 20,000 stars that stay points)
and "image" (an equirectangular PNG or JPEG: longitude atan2(y, x) across, latitude from +z at
the top). The shader codes BHLUT_SKY_<KIND> are generated from KINDS."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bhlut import sky_table, store

KINDS = ("none", "grid", "stars", "image")


def defines() -> tuple:
    """`#define` texts of the sky kinds' codes (for gl.header)."""
    return tuple(f"BHLUT_SKY_{k.upper()} {i}" for i, k in enumerate(KINDS))


@dataclass(frozen=True, eq=False)
class Sky:
    kind: str = "none"
    image: np.ndarray | None = field(default=None, repr=False)   # (h, w, 3) uint8, kind image
    lensing: bool = True      # false: the sky seen as in flat space (the shadow stays)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"sky kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if (self.kind == "image") != (self.image is not None):
            raise ValueError("a sky image goes with kind \"image\" (and only with it)")


def load_image(path) -> np.ndarray:
    """An equirectangular sky image as (h, w, 3) uint8 (Pillow: PNG, JPEG, ...); one-line
    errors for a missing or unreadable file."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            arr = np.asarray(im.convert("RGB"))
    except FileNotFoundError:
        raise ValueError(f"sky image {str(path)!r} does not exist") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"sky image {str(path)!r} cannot be read as an image: {exc}") from None
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise ValueError(f"sky image {str(path)!r} is too small ({arr.shape[1]}x{arr.shape[0]})")
    return arr


def table(folder=None) -> np.ndarray:
    """The sky table's data (SKY_NV, SKY_NX) float32, from the store (built once, about 5 s)."""
    return store.array("sky", sky_table.spec(), lambda: sky_table.build().data, folder=folder)
