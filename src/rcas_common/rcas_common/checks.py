"""Checks of configuration values: one message shape everywhere."""

from __future__ import annotations

import math
from collections.abc import Iterable


def require(config: object, names: Iterable[str], error: type[Exception], allow_zero: bool = False) -> None:
    """Raise `error` naming the first field that is not a finite positive (or >= 0) number."""
    for name in names:
        value = getattr(config, name)
        ok = isinstance(value, (int, float)) and math.isfinite(value) and (
            value >= 0.0 if allow_zero else value > 0.0)
        if not ok:
            kind = 'a number >= 0' if allow_zero else 'a positive number'
            raise error(f'{type(config).__name__}.{name} must be {kind}, got {value!r}')
