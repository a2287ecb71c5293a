"""Parsing of the sizes, orders and grids that the CLI and scene files share (below both).

Every parser raises `ValueError` naming the option and the value it got.
"""

from __future__ import annotations

from .constants import NODE_BYTES

MIN_MEMORY = 8192   # bytes: the smallest table order (512 nodes)
ORDERS = (1, 2)


def is_power_of_two(n) -> bool:
    """Whether n is an integer power of two (1, 2, 4, ...)."""
    return isinstance(n, int) and not isinstance(n, bool) and n > 0 and n & (n - 1) == 0


def check_grid_sizes(sizes, what: str = "grid sizes") -> None:
    """Raise `ValueError` unless every size is a power of two >= 2."""
    if any(not is_power_of_two(n) or n < 2 for n in sizes):
        raise ValueError(f"{what} must be powers of two >= 2, got {tuple(sizes)}")


def parse_memory(text, option: str = "--memory") -> int:
    """'64MB' / '64MiB' / '4096KB' / '1GB' -> bytes (MB = 2^20 bytes, as in the paper's
    Table 2; a bare number is MB); a power of two of at least 8 KB."""
    t = str(text).strip().upper().replace("IB", "B")
    units = {"GB": 1 << 30, "MB": 1 << 20, "KB": 1 << 10, "B": 1}
    for suffix, mult in units.items():
        if t.endswith(suffix):
            num = t[: -len(suffix)]
            break
    else:
        num, mult = t, 1 << 20
    try:
        value = float(num)
    except ValueError:
        raise ValueError(f"{option} must look like 64MB, got {text!r}") from None
    if not value == value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{option} must be a finite size like 64MB, got {text!r}")
    nbytes = int(round(value * mult))
    if not is_power_of_two(nbytes) or nbytes < MIN_MEMORY:
        raise ValueError(f"{option} must be a power of two of at least 8KB, got {text!r}")
    return nbytes


def parse_orders(value, option: str = "--orders") -> tuple:
    """'1,2' or a list [1, 2] -> the sorted tuple of ray orders."""
    items = value.split(",") if isinstance(value, str) else value
    try:
        if isinstance(items, (str, bytes)) or any(isinstance(x, (bool, float)) for x in items):
            raise TypeError
        orders = tuple(sorted({int(x) for x in items if str(x).strip()}))
    except (ValueError, TypeError):
        raise ValueError(f"{option} must be a list like 1,2, got {value!r}") from None
    if not orders or any(o not in ORDERS for o in orders):
        raise ValueError(f"{option} must be 1, 2 or 1,2, got {value!r}")
    return orders


def parse_grid(text, option: str = "--split") -> tuple:
    """'32x64x128' -> (nv, nu, nt), each a power of two >= 2."""
    try:
        sizes = tuple(int(x) for x in str(text).lower().split("x"))
        if len(sizes) != 3:
            raise ValueError
    except ValueError:
        raise ValueError(f"{option} must look like 32x64x128, got {text!r}") from None
    if any(not is_power_of_two(n) or n < 2 for n in sizes):
        raise ValueError(f"{option} sizes must be powers of two >= 2, got {text!r}")
    return sizes


def memory_nodes(memory_bytes: int) -> int:
    """Nodes of a per-order memory."""
    return memory_bytes // NODE_BYTES
