"""Mamdani fuzzy inference of the fuzzy-PID gains (paper section 4.1, Table 1) and its fast lookup table.

What the paper fixes: two inputs e and de on [-3, 3]; seven sets NB, NM, NS, Z, PS, PM, PB; Z-type,
triangular and S-type membership functions; the 49 rules of Table 1 (rows are e, columns de, each cell
Kp/Ki/Kd); outputs Kp in [0.1, 5.0], Ki in [0.05, 2.0], Kd in [0.001, 0.1]; centroid defuzzification.

What the paper leaves open, and what was chosen here:

* Set spacing: the seven sets are spread evenly, centres at -3, -2, ..., 3 on the inputs (one unit apart)
  and at lo + k (hi - lo)/6 on each output domain. Evenly spaced sets are the textbook default and the
  paper gives no other break points.
* Shapes (inputs and outputs alike): NB is the Z-type spline ``zmf(x, c0, c1)`` (1 up to the first centre,
  0 from the second), PB the S-type spline ``smf(x, c5, c6)``, the five middle sets triangles
  ``trimf(x, c_{k-1}, c_k, c_{k+1})``. These are MATLAB's / scikit-fuzzy's ``zmf``/``smf``/``trimf``,
  the functions the paper names. With this partition at most two sets of each input are non-zero at any
  point, so at most four rules fire at once.
* Inference: Mamdani, AND = min, implication = min (clipping), aggregation = max.
* Defuzzification: centroid of the aggregated set on a uniform grid of ``centroid_points`` (default 1001)
  points per output domain, trapezoidal weights. The grid error of the centroid is below 1e-5 of the output
  range (checked against a 20001-point grid in the tests).

Two evaluators share one ``FuzzyPidInference`` definition: ``FuzzyPidInference.gains`` (the exact
inference, numpy, about 30 us; used for design and as the reference) and ``FuzzyGainTable`` (a precomputed
grid with bilinear interpolation in plain Python floats, for the per-tick path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

SET_NAMES: tuple[str, ...] = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")
"""The seven linguistic sets, in order from the most negative to the most positive."""

INPUT_RANGE: tuple[float, float] = (-3.0, 3.0)
"""Universe of both inputs e and de (after scaling)."""

OUTPUT_RANGES: tuple[tuple[float, float], ...] = ((0.1, 5.0), (0.05, 2.0), (0.001, 0.1))
"""Universes of Kp, Ki and Kd (paper section 4.1)."""

TABLE1_ROWS: dict[str, str] = {
    # Paper Table 1 exactly as printed: row = e, columns = de from NB to PB, cell = Kp/Ki/Kd.
    "NB": "PB/NB/PS PM/NB/PS PM/NM/Z PS/NM/Z PS/NS/Z Z/Z/NS Z/Z/NM",
    "NM": "PM/NB/PS PM/NM/Z PS/NM/Z PS/NS/Z Z/Z/NS Z/Z/NM NS/Z/NM",
    "NS": "PM/NM/Z PS/NS/Z PS/NS/Z Z/Z/NS Z/Z/NM NS/Z/NM NS/PS/NM",
    "Z": "PS/NM/Z PS/NS/Z Z/Z/NS Z/Z/NM NS/Z/NM NS/PS/NM NM/PS/NM",
    "PS": "PS/NS/Z Z/Z/NS Z/Z/NM NS/Z/NM NS/PS/NM NM/PS/NM NM/PM/NM",
    "PM": "Z/Z/NS Z/Z/NM NS/Z/NM NS/PS/NM NM/PS/NM NM/PM/NM NB/PM/NS",
    "PB": "Z/Z/NM NS/Z/NM NS/Z/NM NS/PS/NM NM/PM/NM NB/PM/NS NB/PB/NS",
}


def parse_rule_table(rows: dict[str, str]) -> tuple[tuple[tuple[int, int, int], ...], ...]:
    """Turn the printed table into indices: ``result[i_e][i_de] = (kp_set, ki_set, kd_set)``."""
    index = {name: k for k, name in enumerate(SET_NAMES)}
    table = []
    for e_name in SET_NAMES:
        cells = rows[e_name].split()
        if len(cells) != len(SET_NAMES):
            raise ValueError(f"row {e_name} has {len(cells)} cells, expected {len(SET_NAMES)}")
        row = []
        for cell in cells:
            parts = cell.split("/")
            if len(parts) != 3:
                raise ValueError(f"cell {cell!r} of row {e_name} is not Kp/Ki/Kd")
            row.append((index[parts[0]], index[parts[1]], index[parts[2]]))
        table.append(tuple(row))
    return tuple(table)


RULES = parse_rule_table(TABLE1_ROWS)
"""``RULES[i_e][i_de] = (kp_set, ki_set, kd_set)`` as set indices 0 (NB) .. 6 (PB)."""


def set_centres(lo: float, hi: float) -> tuple[float, ...]:
    """Centres of the seven evenly spaced sets on [lo, hi]."""
    step = (hi - lo) / (len(SET_NAMES) - 1)
    return tuple(lo + k * step for k in range(len(SET_NAMES)))


def _zmf(x: float, a: float, b: float) -> float:
    if x <= a:
        return 1.0
    if x >= b:
        return 0.0
    if x < 0.5 * (a + b):
        return 1.0 - 2.0 * ((x - a) / (b - a)) ** 2
    return 2.0 * ((x - b) / (b - a)) ** 2


def _smf(x: float, a: float, b: float) -> float:
    return 1.0 - _zmf(x, a, b)


def _trimf(x: float, a: float, b: float, c: float) -> float:
    if x <= a or x >= c:
        return 0.0
    if x <= b:
        return (x - a) / (b - a)
    return (c - x) / (c - b)


def memberships(x: float, lo: float, hi: float) -> tuple[float, ...]:
    """Membership degrees of x in the seven sets NB..PB on [lo, hi] (Z-type, triangles, S-type)."""
    c = set_centres(lo, hi)
    last = len(c) - 1
    out = [_zmf(x, c[0], c[1])]
    out.extend(_trimf(x, c[k - 1], c[k], c[k + 1]) for k in range(1, last))
    out.append(_smf(x, c[last - 1], c[last]))
    return tuple(out)


def memberships_array(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Vectorised ``memberships``: shape (7, len(x))."""
    x = np.asarray(x, dtype=float)
    c = set_centres(lo, hi)
    step = c[1] - c[0]
    out = np.empty((len(c), x.size))
    t = np.clip((x - c[0]) / step, 0.0, 1.0)  # Z-type between c0 and c1
    out[0] = np.where(t < 0.5, 1.0 - 2.0 * t * t, 2.0 * (1.0 - t) ** 2)
    for k in range(1, len(c) - 1):
        out[k] = np.clip(1.0 - np.abs(x - c[k]) / step, 0.0, None)
    t = np.clip((x - c[-2]) / step, 0.0, 1.0)  # S-type between c5 and c6
    out[-1] = np.where(t < 0.5, 2.0 * t * t, 1.0 - 2.0 * (1.0 - t) ** 2)
    return out


@dataclass(frozen=True)
class FuzzyPidInference:
    """The exact Mamdani inference of Table 1 (min/min/max, centroid on a uniform grid).

    ``centroid_points``: grid points per output domain used by the centroid (see module docstring).
    """

    centroid_points: int = 1001
    # built in __post_init__: per output, the centroid grid, its weights and the membership of each set
    _grids: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _weights: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _sets: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.centroid_points < 11:
            raise ValueError("centroid_points must be >= 11")
        grids = []
        sets = []
        weights = []
        for lo, hi in OUTPUT_RANGES:
            y = np.linspace(lo, hi, self.centroid_points)
            w = np.ones_like(y)
            w[0] = w[-1] = 0.5  # trapezoidal rule
            for arr in (y, w):
                arr.flags.writeable = False
            mf = memberships_array(y, lo, hi)
            mf.flags.writeable = False
            grids.append(y)
            weights.append(w)
            sets.append(mf)
        object.__setattr__(self, "_grids", tuple(grids))
        object.__setattr__(self, "_weights", tuple(weights))
        object.__setattr__(self, "_sets", tuple(sets))

    @staticmethod
    def clip_input(x: float) -> float:
        lo, hi = INPUT_RANGE
        return lo if x < lo else hi if x > hi else float(x)

    @staticmethod
    def consequent_strengths(e: float, de: float) -> list[list[float]]:
        """Firing strength of each output set: ``result[k_out][set] = max over rules with that set of
        min(mu_e, mu_de)``. Because min-clipping is monotone in the strength, max-aggregating the clipped
        rules equals clipping each output set once by this strength."""
        mu_e = memberships(FuzzyPidInference.clip_input(e), *INPUT_RANGE)
        mu_de = memberships(FuzzyPidInference.clip_input(de), *INPUT_RANGE)
        strengths = [[0.0] * len(SET_NAMES) for _ in OUTPUT_RANGES]
        for i, me in enumerate(mu_e):
            if me <= 0.0:
                continue
            for j, md in enumerate(mu_de):
                if md <= 0.0:
                    continue
                w = me if me < md else md
                for k, s in enumerate(RULES[i][j]):
                    if w > strengths[k][s]:
                        strengths[k][s] = w
        return strengths

    def gains(self, e: float, de: float) -> tuple[float, float, float]:
        """(Kp, Ki, Kd) for scaled inputs e, de (clipped to [-3, 3])."""
        if not (math.isfinite(e) and math.isfinite(de)):
            raise ValueError(f"fuzzy inputs must be finite, got e={e!r}, de={de!r}")
        out = []
        for k, strength in enumerate(self.consequent_strengths(e, de)):
            w = np.asarray(strength)[:, None]
            agg = np.minimum(w, self._sets[k]).max(axis=0) * self._weights[k]
            out.append(float(np.dot(agg, self._grids[k]) / agg.sum()))
        return out[0], out[1], out[2]

    def gains_grid(self, e: np.ndarray, de: np.ndarray, chunk: int = 512) -> np.ndarray:
        """Exact inference at many points at once: returns shape (3, len(e)). Same maths as ``gains``."""
        e = np.clip(np.asarray(e, dtype=float).ravel(), *INPUT_RANGE)
        de = np.clip(np.asarray(de, dtype=float).ravel(), *INPUT_RANGE)
        if e.shape != de.shape:
            raise ValueError("e and de must have the same number of points")
        mu_e = memberships_array(e, *INPUT_RANGE)  # (7, N)
        mu_de = memberships_array(de, *INPUT_RANGE)
        fire = np.minimum(mu_e[:, None, :], mu_de[None, :, :])  # (7, 7, N)
        out = np.empty((len(OUTPUT_RANGES), e.size))
        for k in range(len(OUTPUT_RANGES)):
            strength = np.zeros((len(SET_NAMES), e.size))
            for i in range(len(SET_NAMES)):
                for j in range(len(SET_NAMES)):
                    s = RULES[i][j][k]
                    np.maximum(strength[s], fire[i, j], out=strength[s])
            for start in range(0, e.size, chunk):
                w = strength[:, start : start + chunk]  # (7, n)
                agg = np.minimum(w[:, :, None], self._sets[k][:, None, :]).max(axis=0)  # (n, P)
                agg = agg * self._weights[k]
                out[k, start : start + chunk] = agg @ self._grids[k] / agg.sum(axis=1)
        return out


class FuzzyGainTable:
    """Fast path: the exact inference sampled on a ``points`` x ``points`` grid over [-3, 3]^2 and
    interpolated bilinearly, in plain Python floats (about 3-4 us per call here).

    The default 61 x 61 grid (step 0.1) puts a node on every set centre and every half-way point, where
    the Z/S splines and the triangles have their kinks; its measured error against the exact inference is
    in the tests (limit 1.5 % of each output range).
    """

    __slots__ = ("points", "_lo", "_inv_step", "_last", "_kp", "_ki", "_kd")

    def __init__(
        self, inference: FuzzyPidInference | None = None, points: int = 61, values: np.ndarray | None = None
    ):
        """`values`: the grid as `grid_values()` returns it (e.g. kept from an earlier build); the
        inference is then not run."""
        if points < 2:
            raise ValueError("points must be >= 2")
        lo, hi = INPUT_RANGE
        if values is None:
            inference = inference or FuzzyPidInference()
            axis = np.linspace(lo, hi, points)
            ee, dd = np.meshgrid(axis, axis, indexing="ij")
            values = inference.gains_grid(ee.ravel(), dd.ravel())
        elif np.shape(values) != (len(OUTPUT_RANGES), points * points):
            raise ValueError(f"values must have shape (3, {points * points}), got {np.shape(values)}")
        self.points = points
        self._lo = lo
        self._inv_step = (points - 1) / (hi - lo)
        self._last = points - 2
        self._kp, self._ki, self._kd = (tuple(float(v) for v in row) for row in values)

    def grid_values(self) -> np.ndarray:
        """The sampled exact inference, shape (3, points**2): Kp, Ki, Kd rows, e-major."""
        return np.array([self._kp, self._ki, self._kd])

    def gains(self, e: float, de: float) -> tuple[float, float, float]:
        """(Kp, Ki, Kd) by bilinear interpolation; inputs clipped to [-3, 3]."""
        x = (e - self._lo) * self._inv_step
        y = (de - self._lo) * self._inv_step
        if not (x == x and y == y):  # NaN check without a function call
            raise ValueError(f"fuzzy inputs must be finite, got e={e!r}, de={de!r}")
        last = self._last
        if x <= 0.0:
            i, fx = 0, 0.0
        else:
            i = int(x)
            if i > last:
                i, fx = last, 1.0
            else:
                fx = x - i
        if y <= 0.0:
            j, fy = 0, 0.0
        else:
            j = int(y)
            if j > last:
                j, fy = last, 1.0
            else:
                fy = y - j
        n = self.points
        a = i * n + j
        b = a + n
        w00 = (1.0 - fx) * (1.0 - fy)
        w01 = (1.0 - fx) * fy
        w10 = fx * (1.0 - fy)
        w11 = fx * fy
        kp = self._kp
        ki = self._ki
        kd = self._kd
        return (
            w00 * kp[a] + w01 * kp[a + 1] + w10 * kp[b] + w11 * kp[b + 1],
            w00 * ki[a] + w01 * ki[a + 1] + w10 * ki[b] + w11 * ki[b + 1],
            w00 * kd[a] + w01 * kd[a + 1] + w10 * kd[b] + w11 * kd[b + 1],
        )


@lru_cache(maxsize=4)
def default_inference(centroid_points: int = 1001) -> FuzzyPidInference:
    """The shared (immutable) exact inference."""
    return FuzzyPidInference(centroid_points)


@lru_cache(maxsize=4)
def default_gain_table(points: int = 61) -> FuzzyGainTable:
    """The shared (immutable) lookup table; built once per process on first use (about 0.3 s)."""
    return FuzzyGainTable(default_inference(), points)
