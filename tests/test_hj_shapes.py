"""Sets as signed distances: each primitive against a brute-force distance to its sampled
boundary and an independent membership test, |grad| = 1 away from kinks, the combinations'
exactness where the algebra says, moving sets against their shifted copy, numpy against
jax.numpy, and the short syntax and shape files round trip with one-line errors."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from hjreach import (
    Complement,
    Cylinder,
    Grown,
    HalfPlane,
    Intersection,
    Moving,
    Polygon,
    Rectangle,
    Union,
    shape_spec,
)
from hjreach.shapes import shape_from_config

RNG = np.random.default_rng(3)
POINTS = RNG.uniform(-3, 3, (4000, 2))
TRIANGLE = ((-1.0, -0.5), (1.5, -1.0), (0.2, 1.4))


def boundary(kind: str) -> tuple[np.ndarray, callable]:
    """(dense samples of the boundary, membership) of each primitive, written independently of
    hjreach.shapes: the boundary as points, the inside as inequalities."""
    t = np.linspace(0, 1, 4001)[:-1]
    if kind == "circle":
        a = 2 * np.pi * t
        return np.stack(
            [0.3 + 1.2 * np.cos(a), -0.2 + 1.2 * np.sin(a)], -1
        ), lambda p: np.hypot(p[:, 0] - 0.3, p[:, 1] + 0.2) < 1.2
    if kind == "box":
        lo, hi = np.array([-1.0, -0.5]), np.array([1.5, 0.8])
        corners = [lo, (hi[0], lo[1]), hi, (lo[0], hi[1]), lo]
        return _edges(corners, t), lambda p: np.all((p > lo) & (p < hi), -1)
    if kind == "polygon":
        v = [np.array(c) for c in (*TRIANGLE, TRIANGLE[0])]
        centroid = np.mean(TRIANGLE, 0)

        def side(a, b, q):
            return (b[0] - a[0]) * (q[..., 1] - a[1]) - (b[1] - a[1]) * (q[..., 0] - a[0])

        def inside(p):  # the same side of every edge as the centroid
            ok = np.ones(len(p), bool)
            for a, b in zip(v, v[1:], strict=False):
                ok &= np.sign(side(a, b, p)) == np.sign(side(a, b, centroid))
            return ok

        return _edges(v, t), inside
    if kind == "halfplane":  # 2x - y <= 1, sampled along its line over a long stretch
        s = np.linspace(-10, 10, 20001)
        return np.stack([s, 2 * s - 1], -1), lambda p: 2 * p[:, 0] - p[:, 1] < 1
    raise KeyError(kind)


def _edges(corners, t):
    pairs = zip(corners, corners[1:], strict=False)
    return np.concatenate([np.outer(1 - t, a) + np.outer(t, b) for a, b in pairs])


PRIMITIVES = {
    "circle": Cylinder((0.3, -0.2), 1.2, (0, 1)),
    "box": Rectangle((-1.0, -0.5), (1.5, 0.8), (0, 1)),
    # clockwise on purpose: either orientation is one polygon
    "polygon": Polygon(TRIANGLE[::-1], (0, 1)),
    "halfplane": HalfPlane((2.0, -1.0), 1.0, (0, 1)),
}


def brute_distance(samples, points):
    d2 = ((points[:, None, :] - samples[None, :, :]) ** 2).sum(-1)
    return np.sqrt(d2.min(1))


def gradient_norm(shape, points, eps=1e-6):
    g = [
        (shape.signed_distance(points + e) - shape.signed_distance(points - e)) / (2 * eps)
        for e in (np.array([eps, 0.0]), np.array([0.0, eps]))
    ]
    return np.hypot(*g)


@pytest.mark.parametrize("kind", list(PRIMITIVES))
def test_each_primitive_is_the_exact_signed_distance(kind):
    shape = PRIMITIVES[kind]
    samples, inside = boundary(kind)
    points = POINTS[:600]
    sdf = shape.signed_distance(points)
    spacing = np.linalg.norm(np.diff(samples[:2], axis=0))
    assert np.allclose(np.abs(sdf), brute_distance(samples, points), atol=spacing)
    assert np.array_equal(sdf < 0, inside(points))
    assert 0.05 < np.mean(sdf < 0) < 0.95  # both signs were tested


@pytest.mark.parametrize("kind", list(PRIMITIVES))
def test_gradient_norm_is_one_away_from_kinks(kind):
    norm = gradient_norm(PRIMITIVES[kind], POINTS)
    # kinks (a box's or polygon's medial axis, a circle's centre) are a null set: a central
    # difference of 1e-6 straddles one for a handful of the 4000 points at most
    assert np.mean(np.abs(norm - 1) < 1e-5) > 0.997


def test_combinations_keep_the_sign_and_are_exact_where_the_algebra_is():
    a, b = PRIMITIVES["circle"], PRIMITIVES["box"]
    da, db = a.signed_distance(POINTS), b.signed_distance(POINTS)
    union, both, outside = a | b, a & b, ~a
    assert isinstance(union, Union) and isinstance(both, Intersection)
    assert isinstance(outside, Complement)
    u, i, c = (s.signed_distance(POINTS) for s in (union, both, outside))
    assert np.array_equal(u <= 0, (da <= 0) | (db <= 0))
    assert np.array_equal(i <= 0, (da <= 0) & (db <= 0))
    assert np.array_equal(c, -da)
    # exact outside a union: the distance to the nearest part, against both boundaries sampled
    samples = np.concatenate([boundary("circle")[0], boundary("box")[0]])
    out = u > 0
    truth = brute_distance(samples, POINTS[out][:400])
    assert np.allclose(u[out][:400], truth, atol=2e-3)
    for shape in (union, both, outside):
        assert np.mean(np.abs(gradient_norm(shape, POINTS) - 1) < 1e-5) > 0.99


def test_grown_offsets_the_set_by_its_margin():
    a = PRIMITIVES["circle"]
    grown, shrunk = a.grown(0.25), Grown(a, -0.25)
    p = POINTS
    assert np.allclose(
        grown.signed_distance(p), Cylinder(a.center, 1.45, a.dims).signed_distance(p)
    )
    assert np.allclose(
        shrunk.signed_distance(p), Cylinder(a.center, 0.95, a.dims).signed_distance(p)
    )


def test_a_moving_set_is_its_shape_shifted_along_the_path():
    disk = Cylinder((0.0, 0.0), 0.5, (0, 1))
    moving = Moving(disk, (1.0, 3.0), ((0.0, 0.0), (2.0, -1.0)), (0, 1))
    assert moving.moving and not disk.moving and (moving | disk).moving
    for tau, shift in (
        (0.0, (0, 0)),
        (1.0, (0, 0)),
        (2.0, (1, -0.5)),
        (3.0, (2, -1)),
        (9.0, (2, -1)),
    ):
        expected = disk.signed_distance(POINTS - np.array(shift))
        assert np.allclose(moving.signed_distance(POINTS, tau), expected)
    # the offset moves only the axes it names: a 3-D state keeps its third coordinate
    states = np.concatenate([POINTS, RNG.uniform(-1, 1, (len(POINTS), 1))], 1)
    assert np.allclose(moving.signed_distance(states, 2.0), moving.signed_distance(POINTS, 2.0))


def test_numpy_and_jax_give_the_same_distances():
    shapes = [*PRIMITIVES.values(), PRIMITIVES["circle"] | ~PRIMITIVES["polygon"]]
    shapes.append(Moving(PRIMITIVES["box"], (0.0, 2.0), ((0.0, 0.0), (1.0, 1.0)), (0, 1)))
    cols32 = [jnp.asarray(POINTS[:, 0], jnp.float32), jnp.asarray(POINTS[:, 1], jnp.float32)]
    for shape in shapes:
        ours = np.asarray(shape._sdf(cols32, jnp.float32(1.3), jnp))
        assert np.allclose(ours, shape.signed_distance(POINTS, 1.3), atol=1e-5)


NAMES = ("x", "y", "theta")
SPECS = [
    "circle(x=1, y=0, r=0.5)",
    "ball(x=0, y=0, theta=0, r=2)",
    "box(x=[-1, 1], y=[0, pi/2])",
    "halfplane(x=1, y=-1, le=0.5)",
    "polygon(x=[0, 1, 0], y=[0, 0, 1])",
    "circle(x=0, y=0, r=2) & ~circle(x=0, y=0, r=1) | box(x=[2, 3], y=[0, 1])",
    "union(circle(x=0, y=0, r=1), complement(box(theta=[-1, 1])))",
    "moving(circle(x=0, y=0, r=0.5), t=[0, 5], x=[0, 2], y=[1, 1])",
    "grown(polygon(x=[0, 1, 0], y=[0, 0, 1]), by=-0.1)",
]


@pytest.mark.parametrize("text", SPECS)
def test_the_short_syntax_round_trips(text):
    shape = shape_spec.parse(text, NAMES)
    assert shape_spec.parse(shape.spec(NAMES), NAMES) == shape
    assert shape_from_config(json.loads(json.dumps(shape.to_config()))) == shape


def test_the_syntax_builds_the_shapes_it_names():
    assert shape_spec.parse("circle(y=2, x=1, r=0.5)", NAMES) == Cylinder((1, 2), 0.5, (0, 1))
    assert shape_spec.parse("box(theta=[-1, 1])", NAMES) == Rectangle((-1,), (1,), (2,))
    three = shape_spec.parse("circle(x=0, y=0, r=1) | circle(x=3, y=0, r=1) | box(x=[0, 1])", NAMES)
    assert isinstance(three, Union) and len(three.shapes) == 3  # one union, not nested pairs


@pytest.mark.parametrize(
    "text, names_in_message",
    [
        ("circle(x=1, r=-1)", ["radius"]),
        ("circle(z=1, r=1)", ["'z'", "x, y, theta"]),
        ("blob(x=1)", ["'blob'", "circle"]),
        ("polygon(x=[0, 1, 1, 0], y=[0, 1, 0, 1])", ["convex"]),
        ("circle(x=__import__('os'), r=1)", ["not a number"]),
        ("moving(circle(x=0, r=1), t=[0, 1], x=[0])", ["expected 2"]),
        ("circle(x=1, r=1", ["syntax"]),
        ("circle(x=1)", ["r="]),
        ("box(x=[1, 0])", ["lo < hi"]),
        ("halfplane(x=0, y=0, le=1)", ["zero"]),
    ],
)
def test_a_bad_shape_is_one_line_naming_it(text, names_in_message):
    with pytest.raises(ValueError) as err:
        shape_spec.parse(text, NAMES)
    message = str(err.value)
    assert "\n" not in message and repr(text) in message
    for part in names_in_message:
        assert part in message


def test_files_of_shapes_are_their_union(tmp_path):
    config = Rectangle((2.0,), (3.0,), (0,)).to_config()
    (tmp_path / "a.json").write_text(json.dumps(["circle(x=0, y=0, r=1)", config]))
    (tmp_path / "a.toml").write_text(
        'shapes = ["circle(x=0, y=0, r=1)",\n'
        '          {type = "Rectangle", lo = [2.0], hi = [3.0], dims = [0]}]\n'
    )
    expected = Union((Cylinder((0, 0), 1, (0, 1)), Rectangle((2,), (3,), (0,))))
    assert shape_spec.load(tmp_path / "a.json", NAMES) == expected
    assert shape_spec.load(tmp_path / "a.toml", NAMES) == expected
    assert shape_spec.read([str(tmp_path / "a.json"), "box(y=[0, 1])"], NAMES).shapes[0] == expected
    (tmp_path / "bad.json").write_text('["circle(x=0, y=0, r=1)", "circle(q=1, r=1)"]')
    with pytest.raises(ValueError, match=r"bad.json.*entry 1.*'q'"):
        shape_spec.load(tmp_path / "bad.json", NAMES)
    with pytest.raises(ValueError, match="missing.toml"):
        shape_spec.load(tmp_path / "missing.toml", NAMES)
