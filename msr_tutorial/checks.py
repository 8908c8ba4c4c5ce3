"""Argument checks, one way for the whole package: each returns the value in its plain Python type
or raises `ValueError("<name> must be ..., got <value>")`, which the command line prints as one line.

A count is an integer, never a bool (`True` is not 1 episode); a real number is finite and never a
bool; a seed is an integer in [0, 2**63), the range numpy's generators and our hashes accept.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

__all__ = ["MAX_SEED", "is_int", "is_real", "count", "real", "seed", "flag", "choice"]

MAX_SEED = 2**63 - 1
"""The largest seed any part of the package accepts."""


def is_int(value) -> bool:
    """An integer (Python's or numpy's), not a bool."""
    return isinstance(value, Integral) and not isinstance(value, (bool, np.bool_))


def is_real(value) -> bool:
    """A real number (int or float, Python's or numpy's), not a bool."""
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def count(value, name: str, low: int = 1, high: int | None = None) -> int:
    """An integer in [low, high] (high: no upper bound when None)."""
    if not is_int(value) or value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be an integer {bound}, got {value!r}")
    return int(value)


def real(value, name: str, low: float = -math.inf, high: float = math.inf, low_open: bool = False,
         high_open: bool = False) -> float:
    """A finite number in the interval from `low` to `high` (open at an end where told)."""
    ok = is_real(value) and math.isfinite(value)
    ok = ok and (value > low if low_open else value >= low) and (value < high if high_open else value <= high)
    if not ok:
        if high == math.inf:
            what = f"a finite number {'>' if low_open else '>='} {low:g}" if low > -math.inf else "a finite number"
        else:
            what = f"a finite number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)


def seed(value, name: str = "seed") -> int:
    """A seed: an integer in [0, MAX_SEED]."""
    return count(value, name, 0, MAX_SEED)


def flag(value, name: str) -> bool:
    """True or False (Python's or numpy's bool), nothing else."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def choice(value, name: str, options) -> str:
    """One of `options` (compared with ==)."""
    options = tuple(options)
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {list(options)}, got {value!r}")
    return value
