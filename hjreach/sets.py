"""Control and disturbance sets: axis-aligned boxes and Euclidean balls.

Both give the support function in closed form, which is what makes the Hamiltonian of a
control-affine game exact without any per-point search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """The box ``lo <= u <= hi`` (componentwise)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self):
        lo, hi = tuple(float(v) for v in self.lo), tuple(float(v) for v in self.hi)
        if len(lo) != len(hi) or not lo:
            raise ValueError(f"Box: lo {lo} and hi {hi} must be non-empty and of equal length")
        for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
            if not (np.isfinite(a) and np.isfinite(b)) or a > b:
                raise ValueError(f"Box: component {i} needs finite lo <= hi, got lo={a}, hi={b}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @property
    def ndim(self) -> int:
        return len(self.lo)

    @property
    def max_magnitudes(self) -> tuple[float, ...]:
        return tuple(max(abs(a), abs(b)) for a, b in zip(self.lo, self.hi, strict=True))

    def to_config(self) -> dict:
        return {"type": "Box", "lo": list(self.lo), "hi": list(self.hi)}


@dataclass(frozen=True)
class Ball:
    """The ball ``|u - center| <= radius``."""

    center: tuple[float, ...]
    radius: float

    def __post_init__(self):
        center = tuple(float(v) for v in self.center)
        if not center:
            raise ValueError("Ball: center must have at least one component")
        if not (np.isfinite(self.radius) and self.radius >= 0):
            raise ValueError(f"Ball: radius must be finite and >= 0, got {self.radius}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def ndim(self) -> int:
        return len(self.center)

    @property
    def max_magnitudes(self) -> tuple[float, ...]:
        return tuple(abs(c) + self.radius for c in self.center)

    def to_config(self) -> dict:
        return {"type": "Ball", "center": list(self.center), "radius": self.radius}


def set_from_config(config: dict) -> Box | Ball:
    kind = config.get("type")
    if kind == "Box":
        return Box(tuple(config["lo"]), tuple(config["hi"]))
    if kind == "Ball":
        return Ball(tuple(config["center"]), config["radius"])
    raise ValueError(f"unknown set type {kind!r}; known: Box, Ball")
