"""Trilinear look-up in a regular (z, α, β) table, as a controller uses the compensation grid.

A point p = (z, α, β) inside the grid lies in the cell [v_a[i_a], v_a[i_a + 1]] of each axis a,
at the fraction t_a = (p_a − v_a[i_a]) / (v_a[i_a + 1] − v_a[i_a]) ∈ [0, 1]. The interpolated
value is

    f(p) = Σ_{c ∈ {0,1}³} Π_a w_a(c_a) · f[i_z + c_z, i_α + c_α, i_β + c_β],
    w_a(0) = 1 − t_a,  w_a(1) = t_a,

exact at the nodes and linear along every grid line. An axis with a single value has weight 1
on it and accepts only that value. Nodes without a value (NaN, e.g. unreachable) spoil every
cell they are a corner of: points there, and points outside the grid, get NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

EDGE_TOL = 1e-9
"""A point this far (relative to the axis span, or absolute for a single value) outside an
axis still counts as on its end node."""


def _locate(axis: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell index i (N,), fraction t (N,) and inside flag (N,) of values x along ``axis``."""
    if axis.size == 1:
        inside = np.abs(x - axis[0]) <= EDGE_TOL * max(1.0, abs(axis[0]))
        return np.zeros(x.shape, int), np.zeros(x.shape), inside
    tol = EDGE_TOL * (axis[-1] - axis[0])
    inside = (x >= axis[0] - tol) & (x <= axis[-1] + tol)
    i = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, axis.size - 2)
    t = np.clip((x - axis[i]) / (axis[i + 1] - axis[i]), 0.0, 1.0)
    return i, np.where(inside, t, 0.0), inside


@dataclass(frozen=True)
class TableGrid:
    """Values (n_z, n_α, n_β, k) at the nodes of three increasing axes (z mm, α, β deg)."""

    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    values: np.ndarray

    def __post_init__(self) -> None:
        shape = tuple(a.size for a in self.axes)
        if self.values.shape[:3] != shape:
            raise ValueError(f"values {self.values.shape} do not match the axes {shape}")

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) points (N,3) within the grid's range on every axis."""
        return np.all([_locate(a, points[:, k])[2] for k, a in enumerate(self.axes)], axis=0)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N,k) trilinear values at points (N,3); NaN outside or in a cell without values."""
        points = np.atleast_2d(np.asarray(points, float))
        located = [_locate(a, points[:, k]) for k, a in enumerate(self.axes)]
        inside = np.all([loc[2] for loc in located], axis=0)
        out = np.zeros((points.shape[0], self.values.shape[3]))
        for corner in product((0, 1), repeat=3):
            w = np.ones(points.shape[0])
            index = []
            for (i, t, _), c, axis in zip(located, corner, self.axes):
                w = w * (t if c else 1.0 - t)
                index.append(np.minimum(i + c, axis.size - 1))
            v = self.values[tuple(index)]
            out += np.where(w[:, None] > 0, w[:, None] * v, 0.0)
        out[~inside] = np.nan
        return out
