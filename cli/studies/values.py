"""What a factor value, a generator argument or a run option may be: checks shared by the study's tables.

A study file is TOML, so a value arrives as a bool, an int, a float, a string, a date or a
list; each check takes that value and returns it in its one canonical type (a float factor
given as `5` becomes 5.0, so `5` and `5.0` give the same case), or raises ValueRejected
saying why not. The study file's reader adds the file, line and key.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from utsim.errors import UtsimError

FactorValue = int | float | str
"""A value of a factor, as it is hashed into a case id and written in results.csv."""

LARGEST_SEED = 2**63 - 1


class ValueRejected(UtsimError):
    """A value a factor, a generator argument or a run option cannot take (the reader says where it was)."""


def _number(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueRejected(f"expected a number, got {_shown(value)}")
    if not math.isfinite(value):
        raise ValueRejected(f"expected a finite number, got {value}")
    return float(value)


def _shown(value: object) -> str:
    return repr(value) if isinstance(value, str) else f"{value} ({type(value).__name__})"


def positive(value: object) -> float:
    number = _number(value)
    if number <= 0:
        raise ValueRejected(f"must be positive, got {number:g}")
    return number


def non_negative(value: object) -> float:
    number = _number(value)
    if number < 0:
        raise ValueRejected(f"must be zero or more, got {number:g}")
    return number


def count(value: object) -> int:
    """A whole number of at least 1 (a fleet size)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueRejected(f"expected a whole number, got {_shown(value)}")
    if value < 1:
        raise ValueRejected(f"must be at least 1, got {value}")
    return value


def seed(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueRejected(f"a seed is a whole number, got {_shown(value)}")
    if not 0 <= value <= LARGEST_SEED:
        raise ValueRejected(f"a seed is a whole number from 0 to 2^63 - 1, got {value}")
    return value


def one_of(known: Callable[[], Sequence[str]], what: str) -> Callable[[object], str]:
    """A check that the value is one of `known()` (asked when a value is checked: plug-ins register at run time)."""
    def check(value: object) -> str:
        names = list(known())
        if not isinstance(value, str) or value not in names:
            raise ValueRejected(f"unknown {what} (known: {', '.join(names)})")
        return value

    return check
