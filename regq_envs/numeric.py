"""What counts as a number in regq_envs' arguments: Python's and NumPy's alike.

``np.float32(0.5)`` or ``np.int64(3)`` (what indexing an array or a NumPy sum gives) is accepted
wherever ``0.5`` or ``3`` is; a bool is not a number here, even though Python's ``True`` is an
``int``. NaN and inf are real numbers: callers that need a finite one test it.

>>> import numpy as np
>>> is_real(np.float32(0.5)), is_real(3), is_real(True), is_real("0.5")
(True, True, False, False)
>>> is_integer(np.int64(3)), is_integer(3.0), is_integer(np.bool_(True))
(True, False, False)
"""

from __future__ import annotations

import math
import numbers

__all__ = ["is_finite_real", "is_integer", "is_real"]


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number, Python's or NumPy's; a bool is not."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_finite_real(value: object) -> bool:
    """Whether ``value`` is a real number (:func:`is_real`) that is neither NaN nor infinite."""
    return is_real(value) and math.isfinite(value)  # type: ignore[arg-type]


def is_integer(value: object) -> bool:
    """Whether ``value`` is an integer, Python's or NumPy's (``np.int64``, ...); a bool is not."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
