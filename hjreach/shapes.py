"""Targets as signed distances (negative inside), evaluated on a grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hjreach.grid import Grid


@dataclass(frozen=True)
class Cylinder:
    """Points within `radius` of `center` in the sub-space of `dims` (a ball if dims is all)."""

    center: tuple[float, ...]
    radius: float
    dims: tuple[int, ...]

    def __post_init__(self):
        if len(self.center) != len(self.dims) or not self.dims:
            raise ValueError(f"Cylinder: center {self.center} needs one entry per dim {self.dims}")
        if not self.radius > 0:
            raise ValueError(f"Cylinder: radius must be > 0, got {self.radius}")

    def signed_distance(self, states: np.ndarray) -> np.ndarray:
        sq = sum((states[..., d] - c) ** 2 for d, c in zip(self.dims, self.center, strict=True))
        return np.sqrt(sq) - self.radius

    def to_config(self) -> dict:
        return {
            "type": "Cylinder",
            "center": [float(c) for c in self.center],
            "radius": float(self.radius),
            "dims": [int(d) for d in self.dims],
        }


@dataclass(frozen=True)
class Rectangle:
    """The axis-aligned box lo <= x[dims] <= hi, as an exact signed distance."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    dims: tuple[int, ...]

    def __post_init__(self):
        if not (len(self.lo) == len(self.hi) == len(self.dims)) or not self.dims:
            raise ValueError("Rectangle: lo, hi and dims need the same non-zero length")
        if any(a >= b for a, b in zip(self.lo, self.hi, strict=True)):
            raise ValueError(f"Rectangle: needs lo < hi, got lo={self.lo}, hi={self.hi}")

    def signed_distance(self, states: np.ndarray) -> np.ndarray:
        x = np.stack([states[..., d] for d in self.dims], -1)
        center = (np.asarray(self.lo) + np.asarray(self.hi)) / 2
        half = (np.asarray(self.hi) - np.asarray(self.lo)) / 2
        q = np.abs(x - center) - half
        outside = np.linalg.norm(np.maximum(q, 0), axis=-1)
        return outside + np.minimum(q.max(-1), 0)

    def to_config(self) -> dict:
        return {
            "type": "Rectangle",
            "lo": [float(v) for v in self.lo],
            "hi": [float(v) for v in self.hi],
            "dims": [int(d) for d in self.dims],
        }


def target_values(shape, grid: Grid) -> np.ndarray:
    """The signed distance on the grid, checked to be a usable target."""
    for d in shape.dims:
        if not 0 <= d < grid.ndim:
            raise ValueError(f"target dim {d} is not a dimension of the {grid.ndim}-d grid")
    values = shape.signed_distance(grid.states().astype(np.float64)).astype(np.float32)
    if not np.any(values <= 0):
        raise ValueError(
            f"target {shape.to_config()} contains no grid point: it is empty at this "
            "resolution or lies outside the grid"
        )
    return values


def shape_from_config(config: dict):
    kind = config.get("type")
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in config.items() if k != "type"}
    if kind == "Cylinder":
        return Cylinder(**fields)
    if kind == "Rectangle":
        return Rectangle(**fields)
    raise ValueError(f"unknown target type {kind!r}; known: Cylinder, Rectangle")
