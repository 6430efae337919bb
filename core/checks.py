"""Validation helpers shared by every config dataclass.

Each check raises ConfigError with the field name, the bad value and the allowed range, so a
mistyped preset fails at construction instead of producing silently wrong numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


class ConfigError(ValueError):
    """A config field holds a value outside its allowed range."""


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else repr(x)


def check_number(
    owner: str,
    field: str,
    value: float,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Check lo <= value <= hi (or strict where *_open); returns value as float."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{field} = {value!r} is not a number") from None
    bad_lo = x <= lo if lo_open else x < lo
    bad_hi = x >= hi if hi_open else x > hi
    if math.isnan(x) or bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ConfigError(
            f"{owner}.{field} = {_fmt(value)} is outside the allowed range "
            f"{left}{_fmt(lo)}, {_fmt(hi)}{right}"
        )
    return x


def check_int(owner: str, field: str, value: int, lo: int = 0, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{owner}.{field} = {value!r} must be an integer")
    if value < lo or (hi is not None and value > hi):
        top = "inf" if hi is None else str(hi)
        raise ConfigError(f"{owner}.{field} = {value} is outside the allowed range [{lo}, {top}]")
    return value


def check_interval(
    owner: str,
    field: str,
    value: Sequence[float],
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    allow_empty: bool = True,
) -> tuple[float, float]:
    """Check a (low, high) pair: two numbers, low <= high, both within [lo, hi]."""
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{field} = {value!r} must be a (low, high) pair") from None
    if not (a <= b if allow_empty else a < b):
        raise ConfigError(
            f"{owner}.{field} = ({_fmt(a)}, {_fmt(b)}) is reversed: low must be "
            f"{'<=' if allow_empty else '<'} high"
        )
    if a < lo or b > hi:
        raise ConfigError(
            f"{owner}.{field} = ({_fmt(a)}, {_fmt(b)}) is outside the allowed range "
            f"[{_fmt(lo)}, {_fmt(hi)}]"
        )
    return (a, b)


def check_bool(owner: str, field: str, value: bool) -> bool:
    if type(value) is not bool:
        raise ConfigError(f"{owner}.{field} = {value!r} must be true or false")
    return value


def check_choice(owner: str, field: str, value: str, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ConfigError(f"{owner}.{field} = {value!r} is not one of {', '.join(choices)}")
    return value
