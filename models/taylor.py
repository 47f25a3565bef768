"""Truncated Taylor series arithmetic: exact derivatives of closed-form expressions.

`Taylor.variable(x0, order)` stands for x = x0 + h; pushing it through an expression built
from +, -, *, / and integer powers gives the coefficients of h⁰…h^order of that expression
at x0, exactly up to rounding. The full model's restoring acceleration is written in plain
arithmetic, so the same code yields its value (floats), arrays (numpy) and its Taylor
expansion (this class): the cubic (3-1) and the equivalent linearisation need the second and
third derivatives, and finite differences would cost them digits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class Taylor:
    """Coefficients c[k] of Σ c[k] h^k, truncated at a fixed order."""

    __slots__ = ("c",)
    __array_priority__ = 1000  # keep numpy scalars from swallowing the operator

    def __init__(self, coefficients: Sequence[float] | np.ndarray) -> None:
        self.c = np.asarray(coefficients, dtype=float)

    @classmethod
    def variable(cls, x0: float, order: int) -> Taylor:
        c = np.zeros(order + 1)
        c[0] = x0
        if order >= 1:
            c[1] = 1.0
        return cls(c)

    @property
    def order(self) -> int:
        return len(self.c) - 1

    def derivatives(self) -> np.ndarray:
        """f(x0), f'(x0), f''(x0), …: the coefficients times k!."""
        k = np.arange(len(self.c))
        factorials = np.cumprod(np.concatenate(([1.0], k[1:].astype(float))))
        return self.c * factorials

    def _coerce(self, other: Taylor | float) -> Taylor:
        if isinstance(other, Taylor):
            return other
        c = np.zeros_like(self.c)
        c[0] = float(other)
        return Taylor(c)

    def __add__(self, other: Taylor | float) -> Taylor:
        return Taylor(self.c + self._coerce(other).c)

    __radd__ = __add__

    def __neg__(self) -> Taylor:
        return Taylor(-self.c)

    def __sub__(self, other: Taylor | float) -> Taylor:
        return Taylor(self.c - self._coerce(other).c)

    def __rsub__(self, other: Taylor | float) -> Taylor:
        return Taylor(self._coerce(other).c - self.c)

    def __mul__(self, other: Taylor | float) -> Taylor:
        if not isinstance(other, Taylor):
            return Taylor(self.c * float(other))
        n = len(self.c)
        return Taylor(np.convolve(self.c, other.c)[:n])

    __rmul__ = __mul__

    def reciprocal(self) -> Taylor:
        """1/self by the recurrence of series division (needs c[0] != 0)."""
        a = self.c
        if a[0] == 0.0:
            raise ZeroDivisionError("Taylor series with zero constant term has no reciprocal")
        b = np.zeros_like(a)
        b[0] = 1.0 / a[0]
        for k in range(1, len(a)):
            b[k] = -np.dot(a[1 : k + 1], b[k - 1 :: -1][:k]) / a[0]
        return Taylor(b)

    def __truediv__(self, other: Taylor | float) -> Taylor:
        if not isinstance(other, Taylor):
            return Taylor(self.c / float(other))
        return self * other.reciprocal()

    def __rtruediv__(self, other: Taylor | float) -> Taylor:
        return self._coerce(other) * self.reciprocal()

    def __pow__(self, exponent: int) -> Taylor:
        if not isinstance(exponent, int | np.integer):
            raise TypeError("Taylor supports integer powers only")
        base = self if exponent >= 0 else self.reciprocal()
        result = self._coerce(1.0)
        for _ in range(abs(int(exponent))):
            result = result * base
        return result
