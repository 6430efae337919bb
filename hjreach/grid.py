"""Uniform Cartesian grids with periodic dimensions, boundary padding and interpolation.

Outside the bounds of a non-periodic dimension, interpolation projects the query onto the box
(the value at the nearest boundary point); `Grid.contains` tells which queries were outside.
Periodic dimensions wrap. Ghost cells for the finite differences are filled by extrapolating
away from zero (the signed-distance targets used here grow outward, so the region beyond the
box is treated as farther from the target, never as a source of capture), or linearly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np

BOUNDARIES = ("extrapolate_away_from_zero", "extrapolate")


@dataclass(frozen=True)
class Grid:
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]
    names: tuple[str, ...] = ()
    boundary: str = "extrapolate_away_from_zero"

    def __post_init__(self):
        n = len(self.shape)
        lo, hi = tuple(float(v) for v in self.lo), tuple(float(v) for v in self.hi)
        shape, periodic = tuple(int(s) for s in self.shape), tuple(bool(p) for p in self.periodic)
        names = tuple(self.names) or tuple(f"x{i}" for i in range(n))
        if n == 0 or not (len(lo) == len(hi) == len(periodic) == len(names) == n):
            raise ValueError(
                f"Grid: lo, hi, shape, periodic and names need one entry per dimension, got "
                f"lo={lo}, hi={hi}, shape={shape}, periodic={periodic}, names={names}"
            )
        for name, a, b, s in zip(names, lo, hi, shape, strict=True):
            if not (np.isfinite(a) and np.isfinite(b)) or a >= b:
                raise ValueError(f"Grid: dimension {name!r} needs finite lo < hi, got [{a}, {b}]")
            if s < 3:
                raise ValueError(f"Grid: dimension {name!r} needs at least 3 points, got {s}")
        # one boundary for every dimension, or one per dimension (a tuple)
        kinds = (self.boundary,) if isinstance(self.boundary, str) else tuple(self.boundary)
        if isinstance(self.boundary, str):
            boundary = self.boundary
        elif len(kinds) == n:
            boundary = kinds
        else:
            raise ValueError(f"Grid: boundary {self.boundary!r} needs one entry per dimension")
        for kind in kinds:
            if kind not in BOUNDARIES:
                raise ValueError(f"Grid: boundary {kind!r} is not one of {BOUNDARIES}")
        object.__setattr__(self, "boundary", boundary)
        for attr, value in (("lo", lo), ("hi", hi), ("shape", shape), ("periodic", periodic)):
            object.__setattr__(self, attr, value)
        object.__setattr__(self, "names", names)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @cached_property
    def axes(self) -> tuple[np.ndarray, ...]:
        """Coordinate vectors; a periodic dimension covers [lo, hi) without its endpoint."""
        return tuple(
            np.linspace(a, b, s, endpoint=not p, dtype=np.float64).astype(np.float32)
            for a, b, s, p in zip(self.lo, self.hi, self.shape, self.periodic, strict=True)
        )

    @cached_property
    def spacings(self) -> tuple[float, ...]:
        return tuple(
            (b - a) / (s if p else s - 1)
            for a, b, s, p in zip(self.lo, self.hi, self.shape, self.periodic, strict=True)
        )

    def broadcast_axes(self) -> tuple[jnp.ndarray, ...]:
        """Coordinate vectors shaped to broadcast against the grid (cheap stand-in for states)."""
        return tuple(
            jnp.asarray(ax).reshape([-1 if j == i else 1 for j in range(self.ndim)])
            for i, ax in enumerate(self.axes)
        )

    def states(self) -> np.ndarray:
        return np.stack(np.meshgrid(*self.axes, indexing="ij"), -1)

    def to_config(self) -> dict:
        return {
            "lo": list(self.lo),
            "hi": list(self.hi),
            "shape": list(self.shape),
            "periodic": list(self.periodic),
            "names": list(self.names),
            "boundary": self.boundary if isinstance(self.boundary, str) else list(self.boundary),
        }

    @classmethod
    def from_config(cls, config: dict) -> Grid:
        return cls(
            tuple(config["lo"]),
            tuple(config["hi"]),
            tuple(config["shape"]),
            tuple(config["periodic"]),
            tuple(config.get("names", ())),
            config.get("boundary", "extrapolate_away_from_zero"),
        )

    def permuted(self, order: tuple[int, ...]) -> Grid:
        """The same grid with its axes in `order` (axis a of the result is axis order[a])."""
        pick = lambda xs: tuple(xs[i] for i in order)  # noqa: E731
        boundary = self.boundary if isinstance(self.boundary, str) else pick(self.boundary)
        return Grid(pick(self.lo), pick(self.hi), pick(self.shape), pick(self.periodic),
                    pick(self.names), boundary)  # fmt: skip

    def boundary_of(self, axis: int) -> str:
        return self.boundary if isinstance(self.boundary, str) else self.boundary[axis]

    # -- finite-difference support -------------------------------------------------------------
    def pad(self, values: jnp.ndarray, axis: int, width: int) -> jnp.ndarray:
        """`values` with `width` ghost cells on both ends of `axis`."""
        n = values.shape[axis]

        def take(start, stop):
            return jax.lax.slice_in_dim(values, start, stop, 1, axis)

        if self.periodic[axis]:
            return jnp.concatenate([take(n - width, n), values, take(0, width)], axis=axis)
        first, second = take(0, 1), take(1, 2)
        last, before = take(n - 1, n), take(n - 2, n - 1)
        dist = jnp.arange(1, width + 1, dtype=values.dtype)
        dist = dist.reshape([-1 if j == axis else 1 for j in range(values.ndim)])
        if self.boundary_of(axis) == "extrapolate":
            lo_step, hi_step = first - second, last - before
        else:
            lo_step = jnp.sign(first) * jnp.abs(second - first)
            hi_step = jnp.sign(last) * jnp.abs(last - before)
        left = jnp.flip(first + lo_step * dist, axis=axis)
        right = last + hi_step * dist
        return jnp.concatenate([left, values, right], axis=axis)

    def padded_differences(self, values: jnp.ndarray, axis: int, width: int) -> jnp.ndarray:
        """Divided differences of `pad(values, axis, width)` along `axis` (n + 2 width - 1 of
        them), formed straight from `values`: the ghost cells of an extrapolating boundary have
        constant differences, so the padded array itself is never built."""
        n = values.shape[axis]
        inv_h = 1.0 / self.spacings[axis]

        def take(start, stop):
            return jax.lax.slice_in_dim(values, start, stop, 1, axis)

        inner = take(1, n) - take(0, n - 1)
        if self.periodic[axis]:
            # The differences of the wrapped array, cut from the n cyclic ones, so that XLA
            # forms them in one pass (differencing a wrapped copy took two: 7 % of very_high)
            wrap = take(0, 1) - take(n - 1, n)

            def cut(start, stop):
                return [jax.lax.slice_in_dim(inner, start, stop, 1, axis)] if stop > start else []

            pieces = cut(n - width, n - 1) + [wrap, inner, wrap] + cut(0, width - 1)
            return jnp.concatenate(pieces, axis=axis) * inv_h
        first, second = take(0, 1), take(1, 2)
        last, before = take(n - 1, n), take(n - 2, n - 1)
        if self.boundary_of(axis) == "extrapolate":
            lo_step, hi_step = second - first, last - before
        else:
            lo_step = -jnp.sign(first) * jnp.abs(second - first)
            hi_step = jnp.sign(last) * jnp.abs(last - before)
        reps = [width if j == axis else 1 for j in range(values.ndim)]
        left = jnp.tile(lo_step, reps)
        right = jnp.tile(hi_step, reps)
        return jnp.concatenate([left, inner, right], axis=axis) * inv_h

    def central_gradient(self, values: jnp.ndarray) -> jnp.ndarray:
        """Central differences (one-sided on non-periodic edges); last axis is the dimension."""
        grads = []
        for axis, h in enumerate(self.spacings):
            ax = axis + values.ndim - self.ndim
            if self.periodic[axis]:
                g = (jnp.roll(values, -1, ax) - jnp.roll(values, 1, ax)) / (2 * h)
            else:
                g = jnp.gradient(values, h, axis=ax)
            grads.append(g)
        return jnp.stack(grads, -1)

    # -- interpolation ---------------------------------------------------------------------
    def contains(self, states) -> jnp.ndarray:
        """True where every non-periodic coordinate lies within [lo, hi]."""
        states = jnp.asarray(states)
        inside = jnp.ones(states.shape[:-1], bool)
        for i, (a, b, p) in enumerate(zip(self.lo, self.hi, self.periodic, strict=True)):
            if not p:
                inside &= (states[..., i] >= a) & (states[..., i] <= b)
        return inside

    def cell_weights(self, states) -> tuple[list[jnp.ndarray], list[jnp.ndarray]]:
        """Per dimension: the two bracketing node indices (shape (..., 2)) and their weights."""
        states = jnp.asarray(states, jnp.float32)
        indices, weights = [], []
        for i, (a, s, p, h) in enumerate(
            zip(self.lo, self.shape, self.periodic, self.spacings, strict=True)
        ):
            pos = (states[..., i] - a) / h
            if p:
                pos = jnp.mod(pos, s)
            else:
                pos = jnp.clip(pos, 0.0, s - 1.0)
            i0 = jnp.clip(jnp.floor(pos), 0, s - 1).astype(jnp.int32)
            w1 = pos - i0
            i1 = jnp.mod(i0 + 1, s) if p else jnp.minimum(i0 + 1, s - 1)
            indices.append(jnp.stack([i0, i1], -1))
            weights.append(jnp.stack([1.0 - w1, w1], -1))
        return indices, weights

    def corners(self, states) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Flat (row-major) node indices and weights of the 2^ndim cell corners around each
        state, each (..., 2^ndim): multilinear interpolation is then one gather and a sum."""
        indices, weights = self.cell_weights(states)
        flat, weight, stride = None, None, 1
        for dim in reversed(range(self.ndim)):
            ix, wt = indices[dim] * stride, weights[dim]
            if flat is None:
                flat, weight = ix, wt
            else:
                batch = ix.shape[:-1]
                flat = (ix[..., :, None] + flat[..., None, :]).reshape(*batch, -1)
                weight = (wt[..., :, None] * weight[..., None, :]).reshape(*batch, -1)
            stride *= self.shape[dim]
        return flat, weight

    def interpolate(self, values, states) -> jnp.ndarray:
        """Multilinear interpolation of `values` (grid shape + trailing dims) at `states`."""
        values = jnp.asarray(values)
        trailing = values.shape[self.ndim :]
        flat, weight = self.corners(states)
        table = values.reshape((self.size,) + trailing)
        w = weight.reshape(weight.shape + (1,) * len(trailing))
        return jnp.sum(w * table[flat], axis=weight.ndim - 1)
