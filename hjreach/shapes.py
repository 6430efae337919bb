"""Sets as signed distances (negative inside) over chosen state axes: the targets a game reaches
and the sets it must avoid.

A shape is a frozen dataclass of numbers (its config is its cache identity). The primitives
(`Cylinder`, `Rectangle`, `HalfPlane`, `Polygon`) are exact signed distances. The combinations
are the usual level-set algebra: a union is the min of its parts, an intersection the max, a
complement the negation. The complement stays exact; a union is exact outside it and an
intersection inside it, and elsewhere they keep the right sign and |grad| = 1 away from kinks,
which is all a level-set solver needs of an initial value. `Moving` translates a shape along a
piecewise-linear path in time-to-go, the solver's own clock.

Every shape evaluates with numpy or jax.numpy (`xp`) on coordinate arrays that broadcast (one
per state dimension), so the solver can evaluate a moving set on the grid's broadcast axes
inside its compiled loop without materialising the states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hjreach.grid import Grid


class Shape:
    """Base of the sets: subclasses implement `_sdf(cols, tau, xp)` and `to_config`."""

    dims: tuple[int, ...]

    @property
    def moving(self) -> bool:
        return False

    @property
    def reads(self) -> tuple[int, ...]:
        """The state dims its distance depends on (a static set's values are stored on
        these alone and broadcast over the rest)."""
        return self.dims

    def signed_distance(self, states, time_to_go: float = 0.0):
        """Signed distance at states (..., n): negative inside, zero on the boundary."""
        states = np.asarray(states)
        cols = [states[..., i] for i in range(states.shape[-1])]
        return self._sdf(cols, time_to_go, np)

    def _sdf(self, cols, tau, xp):
        raise NotImplementedError

    def to_config(self) -> dict:
        raise NotImplementedError

    def spec(self, names) -> str:
        """The shape in the short syntax of `hjreach.shape_spec`, axes named by `names`."""
        raise NotImplementedError

    def __or__(self, other):  # a | b | c is one union of three, as the short syntax reads it
        return Union(_flat(Union, self, other))

    def __and__(self, other):
        return Intersection(_flat(Intersection, self, other))

    def __invert__(self):
        return Complement(self)

    def grown(self, margin: float):
        """The set of points within `margin` of this one (a negative margin shrinks it)."""
        return Grown(self, margin)


def _flat(cls, *shapes) -> tuple:
    return tuple(p for s in shapes for p in (s.shapes if type(s) is cls else (s,)))


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _dims(dims, what) -> tuple[int, ...]:
    dims = tuple(int(d) for d in dims)
    if not dims or len(set(dims)) != len(dims) or min(dims) < 0:
        raise ValueError(f"{what}: dims {dims} must be distinct state indices >= 0, at least one")
    return dims


def _num(v: float) -> str:
    return repr(float(v))


def _axis(names, d: int) -> str:
    return names[d] if d < len(names) else f"x{d}"


@dataclass(frozen=True)
class Cylinder(Shape):
    """Points within `radius` of `center` in the sub-space of `dims` (a ball if dims is all)."""

    center: tuple[float, ...]
    radius: float
    dims: tuple[int, ...]

    def __post_init__(self):
        if len(self.center) != len(self.dims) or not self.dims:
            raise ValueError(f"Cylinder: center {self.center} needs one entry per dim {self.dims}")
        if not self.radius > 0:
            raise ValueError(f"Cylinder: radius must be > 0, got {self.radius}")
        object.__setattr__(self, "dims", _dims(self.dims, "Cylinder"))
        object.__setattr__(self, "center", _floats(self.center))
        object.__setattr__(self, "radius", float(self.radius))

    def _sdf(self, cols, tau, xp):
        sq = sum((cols[d] - c) ** 2 for d, c in zip(self.dims, self.center, strict=True))
        return xp.sqrt(sq) - self.radius

    def to_config(self) -> dict:
        return {
            "type": "Cylinder",
            "center": [float(c) for c in self.center],
            "radius": float(self.radius),
            "dims": [int(d) for d in self.dims],
        }

    def spec(self, names) -> str:
        axes = ", ".join(
            f"{_axis(names, d)}={_num(c)}" for d, c in zip(self.dims, self.center, strict=True)
        )
        return f"circle({axes}, r={_num(self.radius)})"


@dataclass(frozen=True)
class Rectangle(Shape):
    """The axis-aligned box lo <= x[dims] <= hi, as an exact signed distance."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    dims: tuple[int, ...]

    def __post_init__(self):
        if not (len(self.lo) == len(self.hi) == len(self.dims)) or not self.dims:
            raise ValueError("Rectangle: lo, hi and dims need the same non-zero length")
        if any(a >= b for a, b in zip(self.lo, self.hi, strict=True)):
            raise ValueError(f"Rectangle: needs lo < hi, got lo={self.lo}, hi={self.hi}")
        object.__setattr__(self, "dims", _dims(self.dims, "Rectangle"))
        object.__setattr__(self, "lo", _floats(self.lo))
        object.__setattr__(self, "hi", _floats(self.hi))

    def _sdf(self, cols, tau, xp):
        # q_i: how far outside the slab of axis i; outside the box the distance is |q+|,
        # inside it is the largest (least negative) q_i
        q = [
            xp.abs(cols[d] - (a + b) / 2) - (b - a) / 2
            for d, a, b in zip(self.dims, self.lo, self.hi, strict=True)
        ]
        outside = xp.sqrt(sum(xp.maximum(qi, 0.0) ** 2 for qi in q))
        largest = q[0]
        for qi in q[1:]:
            largest = xp.maximum(largest, qi)
        return outside + xp.minimum(largest, 0.0)

    def to_config(self) -> dict:
        return {
            "type": "Rectangle",
            "lo": [float(v) for v in self.lo],
            "hi": [float(v) for v in self.hi],
            "dims": [int(d) for d in self.dims],
        }

    def spec(self, names) -> str:
        axes = ", ".join(
            f"{_axis(names, d)}=[{_num(a)}, {_num(b)}]"
            for d, a, b in zip(self.dims, self.lo, self.hi, strict=True)
        )
        return f"box({axes})"


@dataclass(frozen=True)
class Proximity(Shape):
    """States where two points are within `radius` of each other: |x[first] - x[second]| <=
    radius, the capture set of a game played in a fixed frame (both agents' positions in the
    state, hjreach.PlanarPursuitGame). Its value |a - b| - radius is sqrt(2) times the exact
    signed distance in the joint space of both points: the sign, and a gradient of constant
    norm."""

    first: tuple[int, ...]
    second: tuple[int, ...]
    radius: float

    def __post_init__(self):
        first, second = _dims(self.first, "Proximity"), _dims(self.second, "Proximity")
        if len(first) != len(second) or set(first) & set(second):
            raise ValueError(
                f"Proximity: first {first} and second {second} need the same length and no "
                "common dim"
            )
        if not self.radius > 0:
            raise ValueError(f"Proximity: radius must be > 0, got {self.radius}")
        object.__setattr__(self, "first", first)
        object.__setattr__(self, "second", second)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def dims(self):
        return tuple(sorted(self.first + self.second))

    def _sdf(self, cols, tau, xp):
        sq = sum((cols[a] - cols[b]) ** 2 for a, b in zip(self.first, self.second, strict=True))
        return xp.sqrt(sq) - self.radius

    def to_config(self) -> dict:
        return {
            "type": "Proximity",
            "first": [int(d) for d in self.first],
            "second": [int(d) for d in self.second],
            "radius": float(self.radius),
        }

    def spec(self, names) -> str:
        pairs = ", ".join(
            f"{_axis(names, a)}={_axis(names, b)}"
            for a, b in zip(self.first, self.second, strict=True)
        )
        return f"near({pairs}, r={_num(self.radius)})"


@dataclass(frozen=True)
class HalfPlane(Shape):
    """The half-space normal . x[dims] <= offset (a half-plane over two axes)."""

    normal: tuple[float, ...]
    offset: float
    dims: tuple[int, ...]

    def __post_init__(self):
        normal = _floats(self.normal)
        if len(normal) != len(self.dims) or not self.dims:
            raise ValueError(f"HalfPlane: normal {normal} needs one entry per dim {self.dims}")
        if not (all(np.isfinite(normal)) and np.isfinite(self.offset)):
            raise ValueError(f"HalfPlane: normal {normal} and offset must be finite")
        if not np.hypot.reduce(normal) > 0:
            raise ValueError("HalfPlane: the normal must not be zero")
        object.__setattr__(self, "dims", _dims(self.dims, "HalfPlane"))
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "offset", float(self.offset))

    def _sdf(self, cols, tau, xp):
        norm = float(np.sqrt(sum(n * n for n in self.normal)))
        return (sum(n * cols[d] for d, n in zip(self.dims, self.normal, strict=True))
                - self.offset) / norm  # fmt: skip

    def to_config(self) -> dict:
        return {
            "type": "HalfPlane",
            "normal": list(self.normal),
            "offset": self.offset,
            "dims": list(self.dims),
        }

    def spec(self, names) -> str:
        axes = ", ".join(
            f"{_axis(names, d)}={_num(n)}" for d, n in zip(self.dims, self.normal, strict=True)
        )
        return f"halfplane({axes}, le={_num(self.offset)})"


@dataclass(frozen=True)
class Polygon(Shape):
    """A convex polygon over two axes, its vertices in order (either orientation)."""

    vertices: tuple[tuple[float, float], ...]
    dims: tuple[int, ...]

    def __post_init__(self):
        vertices = tuple(_floats(v) for v in self.vertices)
        if len(vertices) < 3 or any(len(v) != 2 for v in vertices):
            raise ValueError(f"Polygon: needs at least 3 vertices (x, y), got {vertices}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("Polygon: vertices must be finite")
        dims = _dims(self.dims, "Polygon")
        if len(dims) != 2:
            raise ValueError(f"Polygon: lies in two axes, got dims {dims}")
        turns = [_cross(a, b, c) for a, b, c in _corners(vertices)]
        # every corner turning the same way, and once around in all (a star turns twice)
        winding = sum(_turn(a, b, c) for a, b, c in _corners(vertices)) / (2 * np.pi)
        same_way = all(t > 0 for t in turns) or all(t < 0 for t in turns)
        if not (same_way and abs(abs(winding) - 1) < 1e-6):
            raise ValueError(
                f"Polygon: vertices {vertices} are not a strictly convex polygon in order "
                "(every corner must turn the same way; no repeated or collinear vertices)"
            )
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "dims", dims)

    def _sdf(self, cols, tau, xp):
        x, y = cols[self.dims[0]], cols[self.dims[1]]
        sign = 1.0 if _cross(*self.vertices[:3]) > 0 else -1.0  # +1: counter-clockwise
        nearest, inside = None, None
        n = len(self.vertices)
        for i in range(n):
            (ax, ay), (bx, by) = self.vertices[i], self.vertices[(i + 1) % n]
            ex, ey = bx - ax, by - ay
            length2 = ex * ex + ey * ey
            t = xp.clip(((x - ax) * ex + (y - ay) * ey) / length2, 0.0, 1.0)
            d2 = (x - ax - t * ex) ** 2 + (y - ay - t * ey) ** 2
            left = sign * (ex * (y - ay) - ey * (x - ax)) >= 0  # on the inner side of the edge
            nearest = d2 if nearest is None else xp.minimum(nearest, d2)
            inside = left if inside is None else inside & left
        distance = xp.sqrt(nearest)
        return xp.where(inside, -distance, distance)

    def to_config(self) -> dict:
        return {
            "type": "Polygon",
            "vertices": [list(v) for v in self.vertices],
            "dims": list(self.dims),
        }

    def spec(self, names) -> str:
        a, b = (_axis(names, d) for d in self.dims)
        xs = ", ".join(_num(v[0]) for v in self.vertices)
        ys = ", ".join(_num(v[1]) for v in self.vertices)
        return f"polygon({a}=[{xs}], {b}=[{ys}])"


def _corners(vertices):
    n = len(vertices)
    return [(vertices[i - 1], vertices[i], vertices[(i + 1) % n]) for i in range(n)]


def _turn(a, b, c) -> float:
    """The signed angle the path a -> b -> c turns by at b."""
    d1, d2 = (b[0] - a[0], b[1] - a[1]), (c[0] - b[0], c[1] - b[1])
    return float(np.arctan2(d1[0] * d2[1] - d1[1] * d2[0], d1[0] * d2[0] + d1[1] * d2[1]))


def _cross(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])


def _parts(shapes, what) -> tuple[Shape, ...]:
    shapes = tuple(shapes)
    if len(shapes) < 2 or not all(isinstance(s, Shape) for s in shapes):
        raise ValueError(f"{what}: needs at least two shapes, got {shapes}")
    return shapes


@dataclass(frozen=True)
class _Combination(Shape):
    """Union and Intersection: a reduction of the shapes' signed distances by `_reduce`."""

    shapes: tuple[Shape, ...]
    _reduce = "minimum"  # the xp function
    _join = " | "  # the short syntax's operator

    def __post_init__(self):
        object.__setattr__(self, "shapes", _parts(self.shapes, type(self).__name__))

    @property
    def dims(self):
        return tuple(sorted({d for s in self.shapes for d in s.reads}))

    @property
    def moving(self) -> bool:
        return any(s.moving for s in self.shapes)

    def _sdf(self, cols, tau, xp):
        reduce = getattr(xp, self._reduce)
        out = self.shapes[0]._sdf(cols, tau, xp)
        for s in self.shapes[1:]:
            out = reduce(out, s._sdf(cols, tau, xp))
        return out

    def to_config(self) -> dict:
        return {"type": type(self).__name__, "shapes": [s.to_config() for s in self.shapes]}

    def spec(self, names) -> str:
        return self._join.join(_operand(s, names) for s in self.shapes)


@dataclass(frozen=True)
class Union(_Combination):
    """Inside any of the shapes: the min of their signed distances."""


@dataclass(frozen=True)
class Intersection(_Combination):
    """Inside every one of the shapes: the max of their signed distances."""

    _reduce = "maximum"
    _join = " & "


@dataclass(frozen=True)
class Complement(Shape):
    """Outside the shape: its negated signed distance (exact)."""

    shape: Shape

    def __post_init__(self):
        if not isinstance(self.shape, Shape):
            raise ValueError(f"Complement: needs a shape, got {self.shape!r}")

    @property
    def dims(self):
        return self.shape.reads

    @property
    def moving(self) -> bool:
        return self.shape.moving

    def _sdf(self, cols, tau, xp):
        return -self.shape._sdf(cols, tau, xp)

    def to_config(self) -> dict:
        return {"type": "Complement", "shape": self.shape.to_config()}

    def spec(self, names) -> str:
        return f"~{_operand(self.shape, names)}"


@dataclass(frozen=True)
class Grown(Shape):
    """The shape grown by `margin` (its signed distance minus the margin; a negative margin
    shrinks it). Exact where the shape's distance is: outside a grown exact shape, inside a
    shrunk one. A policy read from a grid of spacing h is accurate to O(h) at a set's edge,
    and time-optimal paths graze their sets: solving on the avoid set grown, and the target
    shrunk, by about a cell keeps rollouts out of the real avoid set and into the real target
    (tests/test_hj_reach_avoid.py)."""

    shape: Shape
    margin: float

    def __post_init__(self):
        if not isinstance(self.shape, Shape):
            raise ValueError(f"Grown: needs a shape, got {self.shape!r}")
        if not np.isfinite(self.margin):
            raise ValueError(f"Grown: margin must be finite, got {self.margin}")
        object.__setattr__(self, "margin", float(self.margin))

    @property
    def dims(self):
        return self.shape.reads

    @property
    def moving(self) -> bool:
        return self.shape.moving

    def _sdf(self, cols, tau, xp):
        return self.shape._sdf(cols, tau, xp) - self.margin

    def to_config(self) -> dict:
        return {"type": "Grown", "shape": self.shape.to_config(), "margin": self.margin}

    def spec(self, names) -> str:
        return f"grown({self.shape.spec(names)}, by={_num(self.margin)})"


def _operand(shape: Shape, names) -> str:
    text = shape.spec(names)
    return f"({text})" if isinstance(shape, Union | Intersection) else text


@dataclass(frozen=True)
class Moving(Shape):
    """`shape` translated by offsets along `dims`, linear in time-to-go between the knots
    `times` (increasing) and held beyond them: `offsets[k]` is the offset at `times[k]`.

    Time is the solver's time-to-go tau (the time left before the horizon's end), so a set the
    world sees at world time t of a game that ends at T is the set at tau = T - t."""

    shape: Shape
    times: tuple[float, ...]
    offsets: tuple[tuple[float, ...], ...]
    dims: tuple[int, ...]

    def __post_init__(self):
        if not isinstance(self.shape, Shape):
            raise ValueError(f"Moving: needs a shape, got {self.shape!r}")
        dims = _dims(self.dims, "Moving")
        times = _floats(self.times)
        offsets = tuple(_floats(o) for o in self.offsets)
        if not times or len(offsets) != len(times) or any(len(o) != len(dims) for o in offsets):
            raise ValueError(
                f"Moving: needs one offset per time and one component per dim {dims}, got "
                f"times {times}, offsets {offsets}"
            )
        increasing = all(b > a for a, b in zip(times, times[1:], strict=False))
        if not increasing or not np.all(np.isfinite(offsets)):
            raise ValueError(f"Moving: times {times} must increase and offsets be finite")
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "offsets", offsets)

    @property
    def moving(self) -> bool:
        return True

    @property
    def reads(self) -> tuple[int, ...]:
        return tuple(sorted(set(self.dims) | set(self.shape.reads)))

    def offset(self, tau, xp=np):
        """The translation at time-to-go tau, one entry per dim."""
        t = xp.asarray(self.times)
        return [xp.interp(tau, t, xp.asarray([o[k] for o in self.offsets]))
                for k in range(len(self.dims))]  # fmt: skip

    def _sdf(self, cols, tau, xp):
        shifted = list(cols)
        for d, off in zip(self.dims, self.offset(tau, xp), strict=True):
            shifted[d] = cols[d] - off
        return self.shape._sdf(shifted, tau, xp)

    def to_config(self) -> dict:
        return {
            "type": "Moving",
            "shape": self.shape.to_config(),
            "times": list(self.times),
            "offsets": [list(o) for o in self.offsets],
            "dims": list(self.dims),
        }

    def spec(self, names) -> str:
        paths = ", ".join(
            f"{_axis(names, d)}=[{', '.join(_num(o[k]) for o in self.offsets)}]"
            for k, d in enumerate(self.dims)
        )
        times = ", ".join(_num(t) for t in self.times)
        return f"moving({self.shape.spec(names)}, t=[{times}], {paths})"


SHAPES = {
    cls.__name__: cls
    for cls in (
        Cylinder,
        Rectangle,
        HalfPlane,
        Polygon,
        Proximity,
        Union,
        Intersection,
        Complement,
        Grown,
        Moving,
    )
}


def shape_from_config(config: dict) -> Shape:
    kind = config.get("type") if isinstance(config, dict) else None
    if kind not in SHAPES:
        raise ValueError(f"unknown shape type {kind!r}; known: {', '.join(SHAPES)}")
    fields = {k: v for k, v in config.items() if k != "type"}
    if kind in ("Union", "Intersection"):
        return SHAPES[kind](tuple(shape_from_config(s) for s in fields["shapes"]))
    if kind == "Complement":
        return Complement(shape_from_config(fields["shape"]))
    if kind in ("Moving", "Grown"):
        fields["shape"] = shape_from_config(fields["shape"])
    fields = {k: _tuples(v) if k != "shape" else v for k, v in fields.items()}
    try:
        return SHAPES[kind](**fields)
    except TypeError as exc:
        raise ValueError(f"shape {kind}: {exc}") from None


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def check_dims(shape: Shape, ndim: int, what: str = "shape") -> None:
    for d in shape.reads:
        if not 0 <= d < ndim:
            raise ValueError(f"{what} dim {d} is not a dimension of the {ndim}-d grid")


def target_values(shape, grid: Grid, time_to_go: float = 0.0) -> np.ndarray:
    """The signed distance on the grid, checked to be a usable target."""
    check_dims(shape, grid.ndim, "target")
    values = shape.signed_distance(grid.states().astype(np.float64), time_to_go)
    values = values.astype(np.float32)
    if not np.any(values <= 0):
        raise ValueError(
            f"target {shape.to_config()} contains no grid point: it is empty at this "
            "resolution or lies outside the grid"
        )
    return values


def avoid_values(shape, grid: Grid, time_to_go: float = 0.0) -> np.ndarray:
    """The avoid set's signed distance on the grid, checked to leave some grid point free."""
    check_dims(shape, grid.ndim, "avoid set")
    values = shape.signed_distance(grid.states().astype(np.float64), time_to_go)
    values = values.astype(np.float32)
    if not np.any(values > 0):
        raise ValueError(f"avoid set {shape.to_config()} covers the whole grid")
    return values
