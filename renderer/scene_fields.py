"""Reading a scene file's fields: numbers, vectors, colours, flags and tables of known keys,
each refusal one line naming the field and the value (`where.key must be ..., got ...`), an
unknown key with the nearest valid name."""

from __future__ import annotations

import math

import numpy as np


def axis_angle(axis, angle) -> np.ndarray:
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def vec(d, key, where, default=None, n=3):
    x = d.get(key, default)
    try:
        v = np.asarray(x, np.float64)
        ok = v.shape == (n,) and np.all(np.isfinite(v))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{where}.{key} must be a list of {n} numbers, got {x!r}")
    return v


def num(d, key, where, default, lo=None, hi=None, lo_open=True):
    x = d.get(key, default)
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ValueError(f"{where}.{key} must be a number, got {x!r}")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f"{where}.{key} must be {'>' if lo_open else '>='} {lo:g}, got {x!r}")
    if hi is not None and x > hi:
        raise ValueError(f"{where}.{key} must be <= {hi:g}, got {x!r}")
    return float(x)


def known(d, keys, where):
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a table/object, got {d!r}")
    bad = sorted(set(d) - set(keys), key=str)
    if bad:
        import difflib

        near = difflib.get_close_matches(str(bad[0]), keys, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"{where}: unknown field {bad[0]!r} ({hint}known: "
                         f"{', '.join(sorted(keys))})")


def rgb(d, key, where, default):
    if key not in d and default is None:
        return None
    c = vec(d, key, where, default)
    if np.any(c < 0) or np.any(c > 1):
        raise ValueError(f"{where}.{key} must be RGB in [0, 1], got {d.get(key)!r}")
    return tuple(float(x) for x in c)


def same_point(a, b) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b)) <= 1e-9 * max(1.0, float(np.linalg.norm(b)))


def flag(doc, key, default=True) -> bool:
    x = doc.get(key, default)
    if not isinstance(x, bool):
        raise ValueError(f"scene: {key} must be true or false, got {x!r}")
    return x
