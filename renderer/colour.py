"""Colour temperature: blackbody colours and the temperature of an RGB colour.

The paper turns a polygon's RGB colour into a colour temperature so that red and blue shift
become temperature shifts. Here: blackbody spectra (Planck) through the CIE 1931 2-degree
colour-matching functions (the multi-lobe Gaussian fit of Wyman, Sloan and Shirley, JCGT 2013)
to XYZ and linear sRGB, normalised to luminance Y = 1. An RGB colour's temperature is that of
the blackbody of nearest chromaticity; the shader multiplies the colour by
bb(T f) / bb(T) for a frequency ratio f, so a colour is kept where f = 1.
"""

from __future__ import annotations

import functools

import numpy as np

T_MIN, T_MAX, N_T = 1000.0, 40000.0, 256
_XYZ_TO_RGB = np.array([[3.2406, -1.5372, -0.4986],
                        [-0.9689, 1.8758, 0.0415],
                        [0.0557, -0.2040, 1.0570]])


def _lobe(lam, mu, s1, s2):
    s = np.where(lam < mu, s1, s2)
    return np.exp(-0.5 * ((lam - mu) / s) ** 2)


def cmf(lam_nm):
    """CIE 1931 x-bar, y-bar, z-bar (multi-lobe fit), shape (..., 3)."""
    x = (1.056 * _lobe(lam_nm, 599.8, 37.9, 31.0) + 0.362 * _lobe(lam_nm, 442.0, 16.0, 26.7)
         - 0.065 * _lobe(lam_nm, 501.1, 20.4, 26.2))
    y = 0.821 * _lobe(lam_nm, 568.8, 46.9, 40.5) + 0.286 * _lobe(lam_nm, 530.9, 16.3, 31.1)
    z = 1.217 * _lobe(lam_nm, 437.0, 11.8, 36.0) + 0.681 * _lobe(lam_nm, 459.0, 26.0, 13.8)
    return np.stack([x, y, z], -1)


def blackbody_rgb(T) -> np.ndarray:
    """Linear sRGB of blackbodies at temperatures T (K), luminance 1, shape (..., 3)."""
    T = np.asarray(T, np.float64)
    lam = np.linspace(380.0, 780.0, 401)
    planck = lam ** -5 / np.expm1(1.4388e7 / (lam * T[..., None]))  # hc/k = 1.4388e7 nm K
    xyz = planck @ cmf(lam)
    rgb = xyz @ _XYZ_TO_RGB.T
    return rgb / xyz[..., 1:2]


@functools.lru_cache(maxsize=1)
def table() -> tuple:
    """(rgb (N_T, 3) float32 over log T, (log T_min, log T_max)) for the shader's 1D texture;
    computed once (read-only array)."""
    logs = np.linspace(np.log(T_MIN), np.log(T_MAX), N_T)
    rgb = blackbody_rgb(np.exp(logs)).astype(np.float32)
    rgb.flags.writeable = False
    return rgb, (float(logs[0]), float(logs[-1]))


def temperature(rgb) -> np.ndarray:
    """Colour temperature (K) of RGB colours (..., 3): the blackbody of nearest chromaticity."""
    rgb = np.clip(np.asarray(rgb, np.float64), 0.0, None)
    shape = rgb.shape[:-1]
    # per distinct colour, in chunks: the distances are (colours, N_T), not (vertices, N_T)
    # (a model of 500,000 vertices needed 4 GB and 15 s)
    uniq, inv = np.unique(rgb.reshape(-1, 3), axis=0, return_inverse=True)
    bb, _ = table()
    bb = np.clip(bb.astype(np.float64), 0.0, None)
    bbc = bb / bb.sum(-1, keepdims=True)
    c = uniq / np.maximum(uniq.sum(-1, keepdims=True), 1e-12)
    nearest = np.concatenate([((c[i:i + 4096, None, :] - bbc) ** 2).sum(-1).argmin(-1)
                              for i in range(0, len(c), 4096)] or [np.zeros(0, int)])
    logs = np.linspace(np.log(T_MIN), np.log(T_MAX), N_T)
    return np.exp(logs[nearest[inv.ravel()]]).reshape(shape)
