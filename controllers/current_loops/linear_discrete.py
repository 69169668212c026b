"""Plain-Python polynomial and transfer-function helpers for run-time discretisation (no numpy).

Polynomials are lists of coefficients, highest power first (numpy.polyval order).
"""

from __future__ import annotations

import math


def poly_mul(p: list[float], q: list[float]) -> list[float]:
    out = [0.0] * (len(p) + len(q) - 1)
    for i, pi in enumerate(p):
        for j, qj in enumerate(q):
            out[i + j] += pi * qj
    return out


def poly_pow(p: list[float], n: int) -> list[float]:
    out = [1.0]
    for _ in range(n):
        out = poly_mul(out, p)
    return out


def poly_add(p: list[float], q: list[float]) -> list[float]:
    n = max(len(p), len(q))
    p = [0.0] * (n - len(p)) + list(p)
    q = [0.0] * (n - len(q)) + list(q)
    return [a + b for a, b in zip(p, q)]


def poly_eval(p: list[float], x: complex) -> complex:
    acc = 0j
    for c in p:
        acc = acc * x + c
    return acc


def tustin(num_s: list[float], den_s: list[float], tick_s: float, prewarp_rad_s: float | None = None):
    """Bilinear map ``s = c (z - 1)/(z + 1)``, ``c = 2/ts`` or ``w/tan(w ts/2)`` when prewarped at w.

    Returns (num_z, den_z) of equal length, den_z[0] == 1.
    """
    n = len(den_s) - 1
    if len(num_s) - 1 > n:
        raise ValueError("improper transfer function")
    c = 2.0 / tick_s if prewarp_rad_s is None else prewarp_rad_s / math.tan(prewarp_rad_s * tick_s / 2.0)

    def mapped(poly_s: list[float]) -> list[float]:
        deg = len(poly_s) - 1
        out = [0.0]
        for i, coef in enumerate(poly_s):
            power = deg - i  # coefficient of s^power
            term = poly_mul(poly_pow([1.0, -1.0], power), poly_pow([1.0, 1.0], n - power))
            out = poly_add(out, [coef * c**power * t for t in term])
        return out

    num_z, den_z = mapped(num_s), mapped(den_s)
    num_z = [0.0] * (len(den_z) - len(num_z)) + num_z
    lead = den_z[0]
    return [x / lead for x in num_z], [x / lead for x in den_z]


class DiscreteStateSpace:
    """``x[k+1] = A x[k] + B e[k]``, ``u[k] = C x[k] + D e[k]`` in observable canonical form from (num_z, den_z)."""

    def __init__(self, num_z: list[float], den_z: list[float]) -> None:
        if len(num_z) != len(den_z) or abs(den_z[0] - 1.0) > 1e-12:
            raise ValueError("need equal-length num/den with monic den")
        self.d = num_z[0]
        # observable canonical: u = x0 + d e; x_i[k+1] = x_{i+1}[k] + (b_{i+1} - a_{i+1} d) e - a_{i+1} u ...
        # realised directly as direct form II transposed with the output substituted.
        self.b = [num_z[i] - den_z[i] * self.d for i in range(1, len(den_z))]
        self.a = list(den_z[1:])
        self.order = len(self.a)

    def output(self, x: list[float], e: float) -> float:
        return (x[0] if self.order else 0.0) + self.d * e

    def advance(self, x: list[float], e: float) -> list[float]:
        """Next state of the DF-II-transposed realisation for input e (given the unsaturated dynamics)."""
        n = self.order
        y_lin = x[0] if n else 0.0  # strictly proper part of the output
        nxt = [0.0] * n
        for i in range(n):
            nxt[i] = (x[i + 1] if i + 1 < n else 0.0) + self.b[i] * e - self.a[i] * y_lin
        return nxt
